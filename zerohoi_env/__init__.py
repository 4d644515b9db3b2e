"""zerohoi's core (skeleton, motions, bodies, objects, tasks, file formats) and its MuJoCo env.

Importing the package registers the Gymnasium ids (``gym.register_envs(zerohoi_env)``, Gymnasium
1.x's convention); that reads task headers only and loads neither MuJoCo nor the env module.
"""

from zerohoi_env.envs.registration import register_envs

register_envs()
