"""The torch side of GEARS: networks, datasets, training, MANO fitting, inference and scoring. Never imports stages/ or gears/."""
