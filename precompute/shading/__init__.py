"""CPU twins of every node group and shader the add-on builds (tests compare against them)."""
