"""arena: sim, the simulator: robot motion, the lidar model, training goals, batched and Gymnasium
environments, generated arenas, the overhead-camera renderer and the virtual robot and camera processes.

It builds on :mod:`domain` (worlds, geometry, task rules, the camera and marker models), which every other
part shares; nothing outside training, evaluation in simulation, tests and benchmarks imports it.
Importing the package registers the Gymnasium id ``arena/TurtleBot3Nav-v0``; the environment module
itself loads only when an env is made.
"""

import gymnasium

ENV_ID = "arena/TurtleBot3Nav-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="sim.gym_env:TurtleBot3NavEnv")
