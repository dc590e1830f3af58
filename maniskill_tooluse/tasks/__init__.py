"""Tasks: what each task is (:mod:`.spec`, its energy field :mod:`.energy`) and its ManiSkill3
environment (:mod:`.envs`, imported on demand because it imports ManiSkill)."""


def __getattr__(name):
    # `from maniskill_tooluse.tasks import TapePullingEnv` still works, importing the envs on first use.
    if name in ("FishScoopingEnv", "ScissorsHangingEnv", "TapePullingEnv"):
        from . import envs

        return getattr(envs, name)
    raise AttributeError(name)
