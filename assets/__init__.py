"""Shipped, prebuilt hand assets (``*.npz``), installed as the data package ``softhand.assets``."""
