"""Panels and menus: the "Loomlight" panels, Add > Loomlight Cloth Tile, the Image menu entry."""
