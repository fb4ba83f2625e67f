"""Scene object types; every module here is imported when a scene is built (see
:mod:`drivers.sim.scene`). Task issues add their objects as new modules in this package."""
