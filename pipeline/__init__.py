"""The GEARS library: hand model, geometry, data and evaluation. Never imports model/, stages/ or gears/."""
