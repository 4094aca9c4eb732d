"""What every part of arena shares, free of any simulator, tracker or service: the domain core.

Among them: worlds and their geometry (:mod:`domain.world`, :mod:`domain.geometry`, the shipped worlds in
``domain/worlds/``), the task rules and the one outcome vocabulary (:mod:`domain.task`), how a laser scan
becomes the policy's input (:mod:`domain.scan`), the robot's footprint (:mod:`domain.robot`), the camera
model (:mod:`domain.camera`), the fiducial marker dictionaries (:mod:`domain.markers`), the YAML reader
(:mod:`domain.yaml_file`) and the version. A rule defined here is the one rule everywhere: the simulator,
the live agent, the tracker and the evaluation service all build on it.

Import-light by design: third-party libraries only as a module needs them (numpy, pydantic, PyYAML; OpenCV
for the camera and marker models), never torch, gymnasium, Zenoh or a database. This package imports no
other part of arena (the import-linter contracts in ``pyproject.toml`` hold it to that).
"""

__version__ = "0.1.0"
