"""Pictures (matplotlib, optional): angle curves with ROM bands, losses, 3D views, animations."""
