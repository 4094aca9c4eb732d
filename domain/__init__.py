"""What every part of arena shares about the robot and its task, free of any simulator, tracker or service.

Import-light by design (numpy only): the live agent, the evaluation service and the simulator all build on
it, so a rule defined here (how a laser scan becomes the policy's input, the robot's footprint) is the one
rule everywhere.
"""
