"""Node-group builders (Heightfield Cloth, BTF Cloth, BRDF Level) and the materials that use them.

Builders are idempotent: a group is rebuilt under its name, and a group that
fails to build is removed (:func:`.groups.rebuilt_group`).
"""
