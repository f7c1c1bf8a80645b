#!/usr/bin/env bash
# Print the path of a working Python X.Y interpreter: PATH first, then pyenv's versions.
# (A pyenv shim on PATH may exist without that version selected, so each candidate is run.)
want="$1"
candidates=("$(command -v "python$want" 2>/dev/null)")
if command -v pyenv >/dev/null 2>&1; then
  root="$(pyenv root)"
  for p in $(ls -d "$root"/versions/"$want"*/bin/"python$want" 2>/dev/null | sort -V -r); do
    candidates+=("$p")
  done
fi
for p in "${candidates[@]}"; do
  [ -n "$p" ] || continue
  if "$p" -c "import sys; sys.exit(0 if sys.version_info[:2] == tuple(map(int, '$want'.split('.'))) else 1)" 2>/dev/null; then
    echo "$p"; exit 0
  fi
done
exit 1
