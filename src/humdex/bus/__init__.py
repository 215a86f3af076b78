"""The bus between operator, robot, recorder and policy: Redis keys of the TWIST2/HumDex contract and the camera stream."""
