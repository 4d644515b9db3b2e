"""PPO trackers with stable-baselines3: presets, resumable training, policy-only weights.

Presets (:data:`PRESETS`):

- ``paper``: the source paper's table and text: an MLP [1024, 512] with ReLU, learning rate 2e-5,
  gamma 0.99, entropy 0.01, clip 0.2, a constant-variance Gaussian (SB3 learns ``log_std``; we
  freeze it, which is what SB3 allows). Those numbers assume 4,096 GPU environments (millions of
  samples per minute); with 2 CPU workers this lr learns far too slowly.
- ``cpu`` (default): tuned for 2 workers on a 2-core machine. Choices and why: a smaller MLP
  [256, 256] (a forward/backward pass of the paper's net costs more than the env step on this
  CPU), lr 3e-4 (SB3's MuJoCo default; 15x the paper's, as the batch is ~2,000x smaller),
  2 x 1,024 steps per rollout with minibatches of 256 and 5 epochs, a learned ``log_std`` started
  at -1.5 (std 0.22 of the residual range; std 1 throws the PD targets so far from the reference
  that the early episodes all fall within a few steps), no entropy bonus (it fights the small
  initial std), observation normalisation (the observation mixes metres, radians and rad/s), and
  the env's weighted-sum reward (the paper's product is ~0 whenever a labelled hand loses contact,
  which leaves PPO almost no signal on a CPU budget; evaluation never uses the reward).
  These are the usual SB3 MuJoCo settings with the std and network adapted to the residual
  tracking task, not the result of a sweep: the CPU budget of this machine did not allow one.

Training (:func:`train`) runs SubprocVecEnv workers (one torch thread each; two threads contend
badly on two cores), writes TensorBoard logs, a checkpoint every ``checkpoint_every`` steps and
resumes from the last one when run again with the same ``out`` folder. The observation
normaliser's statistics are stored as ``.npz`` next to each checkpoint (never as a pickle).

Policy-only weights (:func:`export_policy`, :func:`load_policy`): the actor's tensors and the
normaliser in one ``.pt`` file read with ``torch.load(weights_only=True)``, plus a JSON record (net
shape, action mode, training record). No optimiser state, no value net: a [256, 256] policy is
0.7 MB, the paper's [1024, 512] 3.7 MB.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from zerohoi_env.envs.registration import ENV_VERSIONS, VERSION
from zerohoi_env.io import atomic_write_bytes, atomic_write_json, write_npz_bytes

POLICY_DIR = Path(__file__).parent / "policies"
ACTIVATIONS = ("relu", "tanh", "elu")


@dataclass(frozen=True)
class PPOConfig:
    net_arch: tuple[int, ...] = (256, 256)
    activation: str = "relu"
    learning_rate: float = 3e-4
    n_steps: int = 1024
    """Steps per worker per rollout."""
    batch_size: int = 256
    n_epochs: int = 5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    clip_range: float = 0.2
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.5
    learn_std: bool = True
    normalize_obs: bool = True
    action_mode: str = "residual"
    reward_mode: str = "sum"
    """The env's reward combination for training: the weighted sum (``cpu``) keeps a learning
    signal when one term collapses (the product is ~0 as soon as a labelled hand loses contact,
    which pd-playback does within a few steps); the paper's product for ``paper``."""
    init_noise: float = 0.02
    """Training episodes start with this seeded initial-state noise (robustness to the
    benchmark's ``init_noise`` seeds); evaluation uses whatever the caller asks."""
    random_start: bool = False
    env_version: int = VERSION
    """The env version trained on (``ZeroHOI/<Task>-v<env_version>``); a policy only fits its own.
    Policies recorded before versions existed were trained on v0."""

    def validate(self) -> PPOConfig:
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation: expected one of {ACTIVATIONS}, got {self.activation!r}")
        if self.reward_mode not in ("sum", "product"):
            raise ValueError(f"reward_mode: expected 'sum' or 'product', got {self.reward_mode!r}")
        if self.action_mode not in ("residual", "absolute"):
            raise ValueError(f"action_mode: expected 'residual' or 'absolute', got {self.action_mode!r}")
        for name in ("learning_rate", "n_steps", "batch_size", "n_epochs"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected a positive value, got {getattr(self, name)!r}")
        if not self.net_arch or min(self.net_arch) <= 0:
            raise ValueError(f"net_arch: expected positive layer sizes, got {self.net_arch!r}")
        return self


PRESETS: dict[str, PPOConfig] = {
    "cpu": PPOConfig(),
    "paper": PPOConfig(
        net_arch=(1024, 512),
        activation="relu",
        learning_rate=2e-5,
        gamma=0.99,
        ent_coef=0.01,
        clip_range=0.2,
        learn_std=False,
        log_std_init=-1.5,
        n_steps=2048,
        batch_size=64,
        n_epochs=10,
        action_mode="absolute",
        reward_mode="product",
    ),
}
"""``paper`` keeps the paper's absolute action mode (actions are target rotations) and product
reward; what the paper does not give (rollout length, minibatch, epochs, GAE, the constant std)
takes SB3's PPO defaults, with the std of ``cpu``. ``cpu`` uses the env's default residual mode,
which starts from pd-playback instead of from nothing."""


def preset(name: str, **overrides: Any) -> PPOConfig:
    """A preset with fields overridden (``None`` values are ignored)."""
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {name!r}")
    fields = {k: v for k, v in overrides.items() if v is not None}
    if "net_arch" in fields:
        fields["net_arch"] = tuple(int(x) for x in fields["net_arch"])
    return replace(PRESETS[name], **fields).validate()


def shipped_policy_path(task: str | os.PathLike) -> Path:
    """``baselines/policies/<Task>.pt`` for a task name or bundle folder (error if not shipped)."""
    name = Path(task).name
    path = POLICY_DIR / f"{name}.pt"
    if not path.is_file():
        shipped = sorted(p.stem for p in POLICY_DIR.glob("*.pt")) if POLICY_DIR.is_dir() else []
        raise ValueError(
            f"method: no shipped PPO policy for task {name!r} (shipped: {', '.join(shipped) or 'none'}); "
            "train one with `zerohoi train` and use ppo:CHECKPOINT"
        )
    return path


# ---------------------------------------------------------------------------------------- env
def _env_factory(task: str, config: PPOConfig, seed: int, rank: int):
    def make():
        import torch

        torch.set_num_threads(1)
        from zerohoi_env.envs.registration import make_env

        env = make_env(
            task,
            version=config.env_version,
            action_mode=config.action_mode,
            init_noise=config.init_noise,
            random_start=config.random_start,
            reward_mode=config.reward_mode,
        )
        env.reset(seed=seed + 1000 * rank)
        env.action_space.seed(seed + 1000 * rank)
        return env

    return make


def make_vec_env(task: str, config: PPOConfig, n_envs: int, seed: int):
    """SubprocVecEnv of ``n_envs`` workers (DummyVecEnv for one) with a VecMonitor."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    fns = [_env_factory(task, config, seed, i) for i in range(n_envs)]
    venv = DummyVecEnv(fns) if n_envs == 1 else SubprocVecEnv(fns, start_method="forkserver")
    venv.seed(seed)
    return VecMonitor(venv)


def _activation(name: str):
    import torch.nn as nn

    return {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}[name]


def new_model(venv, config: PPOConfig, seed: int, tensorboard_log: str | None):
    from stable_baselines3 import PPO

    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=config.learning_rate,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        ent_coef=config.ent_coef,
        clip_range=config.clip_range,
        vf_coef=config.vf_coef,
        max_grad_norm=config.max_grad_norm,
        seed=seed,
        device="cpu",
        tensorboard_log=tensorboard_log,
        verbose=0,
        policy_kwargs=dict(
            net_arch=dict(pi=list(config.net_arch), vf=list(config.net_arch)),
            activation_fn=_activation(config.activation),
            log_std_init=config.log_std_init,
        ),
    )
    if not config.learn_std:
        # Constant variance (the paper's policy): a frozen parameter gets no gradient, so Adam
        # leaves it at log_std_init.
        model.policy.log_std.requires_grad_(False)
    return model


# ------------------------------------------------------------------------ observation scaling
class ObsNormalizer:
    """Running mean/variance of observations (Welford over batches), clipped standard scores."""

    def __init__(self, dim: int, clip: float = 10.0, epsilon: float = 1e-8):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = epsilon
        self.clip = clip
        self.epsilon = epsilon

    def update(self, batch: np.ndarray) -> None:
        batch = np.asarray(batch, dtype=np.float64).reshape(-1, self.mean.shape[0])
        b_mean, b_var, b_count = batch.mean(axis=0), batch.var(axis=0), batch.shape[0]
        delta = b_mean - self.mean
        total = self.count + b_count
        self.mean = self.mean + delta * b_count / total
        self.var = (self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total) / total
        self.count = total

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        z = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z, -self.clip, self.clip).astype(np.float32)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"obs_mean": self.mean, "obs_var": self.var, "obs_count": np.array(self.count), "obs_clip": np.array(self.clip)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> ObsNormalizer:
        norm = cls(len(arrays["obs_mean"]), clip=float(arrays["obs_clip"]))
        norm.mean = np.asarray(arrays["obs_mean"], dtype=np.float64)
        norm.var = np.asarray(arrays["obs_var"], dtype=np.float64)
        norm.count = float(arrays["obs_count"])
        return norm


def normalizing_wrapper(venv, normalizer: ObsNormalizer | None, training: bool = True):
    """A VecEnvWrapper that feeds ``normalizer``-scaled observations to the agent (and updates
    its statistics while ``training``). With ``normalizer=None`` the env is returned as is."""
    if normalizer is None:
        return venv
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class _Normalize(VecEnvWrapper):
        def __init__(self, inner):
            super().__init__(inner)
            self.normalizer = normalizer
            self.training = training

        def _scale(self, obs):
            if self.training:
                self.normalizer.update(obs)
            return self.normalizer(obs)

        def reset(self):
            return self._scale(self.venv.reset())

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = self.normalizer(info["terminal_observation"])
            return self._scale(obs), rewards, dones, infos

    return _Normalize(venv)


# ---------------------------------------------------------------------------- policy-only file
def _actor_tensors(model) -> dict:
    """The actor's weights: the policy MLP, the action head and log_std, as CPU tensors."""
    state = model.policy.state_dict()
    keep = [k for k in state if k.startswith(("mlp_extractor.policy_net.", "action_net.")) or k == "log_std"]
    return {k: state[k].detach().cpu().clone() for k in keep}


def export_policy(model, normalizer: ObsNormalizer | None, path: str | os.PathLike, config: PPOConfig, record: dict | None = None) -> Path:
    """Write policy-only weights ``path`` (.pt) and its JSON record ``path.with_suffix('.json')``."""
    import io

    import torch

    path = Path(path)
    tensors = _actor_tensors(model)
    if normalizer is not None:
        tensors.update({k: torch.as_tensor(v) for k, v in normalizer.arrays().items()})
    buf = io.BytesIO()
    torch.save(tensors, buf)
    atomic_write_bytes(path, buf.getvalue())
    meta = {
        "format": "zerohoi-ppo-policy-v1",
        "obs_layout": current_obs_layout(config.env_version),
        "config": asdict(config),
        "obs_dim": int(model.observation_space.shape[0]),
        "action_dim": int(model.action_space.shape[0]),
        "num_timesteps": int(model.num_timesteps),
        "record": record or {},
    }
    atomic_write_json(path.with_suffix(".json"), meta)
    for p in (path, path.with_suffix(".json")):
        p.chmod(0o644)
    return path


def current_obs_layout(version: int = VERSION) -> list[list]:
    """Env version ``version``'s observation layout ``[[name, size], ...]``: a policy only fits
    the layout it was trained on, so it is recorded with the weights and checked when they are loaded."""
    from zerohoi_env.envs.constants import obs_layout
    from zerohoi_env.envs.track import version_defaults
    from zerohoi_env.hands import NUM_FINGER_DOFS
    from zerohoi_env.sim.model import NUM_HINGES

    sim, _ = version_defaults(version)
    return [[name, int(size)] for name, size in obs_layout(NUM_HINGES + NUM_FINGER_DOFS * sim.fingers)]


@dataclass
class LoadedPolicy:
    """A policy ready to act: ``act(obs) -> action`` in [-1, 1], and its action mode."""

    actor: Any
    normalizer: ObsNormalizer | None
    action_mode: str
    deterministic: bool = True
    log_std: np.ndarray | None = None
    seed: int = 0
    env_version: int = VERSION

    def __post_init__(self):
        self._rng = np.random.default_rng(self.seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        x = self.normalizer(obs) if self.normalizer is not None else np.asarray(obs, dtype=np.float32)
        with torch.no_grad():
            mean = self.actor(torch.as_tensor(x, dtype=torch.float32)[None])[0].numpy()
        if not self.deterministic and self.log_std is not None:
            mean = mean + np.exp(self.log_std) * self._rng.standard_normal(mean.shape)
        return np.clip(mean, -1.0, 1.0)


def _actor_from_tensors(tensors: dict, activation: str):
    import torch.nn as nn

    layers = []
    index = sorted({int(k.split(".")[2]) for k in tensors if k.startswith("mlp_extractor.policy_net.") and k.endswith(".weight")})
    for i in index:
        w, b = tensors[f"mlp_extractor.policy_net.{i}.weight"], tensors[f"mlp_extractor.policy_net.{i}.bias"]
        lin = nn.Linear(w.shape[1], w.shape[0])
        lin.weight.data.copy_(w)
        lin.bias.data.copy_(b)
        layers += [lin, _activation(activation)()]
    head = nn.Linear(tensors["action_net.weight"].shape[1], tensors["action_net.weight"].shape[0])
    head.weight.data.copy_(tensors["action_net.weight"])
    head.bias.data.copy_(tensors["action_net.bias"])
    return nn.Sequential(*layers, head).eval()


def load_policy(path: str | os.PathLike, deterministic: bool = True, seed: int = 0) -> LoadedPolicy:
    """Policy-only weights (``.pt`` + ``.json``) or a stable-baselines3 checkpoint (``.zip``; its
    observation normaliser is read from ``<stem>.obsnorm.npz`` beside it when present).

    A ``.zip`` is SB3's own format, which unpickles parts of the file: load only checkpoints you
    trust. The ``.pt`` format holds tensors only and is read with ``weights_only=True``.
    """
    import torch

    path = resolve_checkpoint(path)
    if path.suffix == ".pt":
        meta_path = path.with_suffix(".json")
        if not meta_path.is_file():
            raise FileNotFoundError(f"checkpoint: {meta_path}: the policy's JSON record is missing")
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != "zerohoi-ppo-policy-v1":
            raise ValueError(f"checkpoint: {meta_path}: unknown format {meta.get('format')!r}")
        version = int(meta["config"].get("env_version", 0))
        if version not in ENV_VERSIONS:
            raise ValueError(f"checkpoint: {path} was trained on env version {version}, which this zerohoi does not have ({ENV_VERSIONS})")
        if meta.get("obs_layout") not in (None, current_obs_layout(version)):
            raise ValueError(f"checkpoint: {path} was trained on another observation layout of the env than this zerohoi's; retrain it")
        tensors = torch.load(path, map_location="cpu", weights_only=True)
        normalizer = None
        if "obs_mean" in tensors:
            normalizer = ObsNormalizer.from_arrays({k: tensors[k].numpy() for k in ("obs_mean", "obs_var", "obs_count", "obs_clip")})
        return LoadedPolicy(
            actor=_actor_from_tensors(tensors, meta["config"]["activation"]),
            normalizer=normalizer,
            action_mode=meta["config"]["action_mode"],
            deterministic=deterministic,
            log_std=tensors["log_std"].numpy() if "log_std" in tensors else None,
            seed=seed,
            env_version=version,
        )
    if path.suffix == ".zip":
        from stable_baselines3 import PPO

        model = PPO.load(path, device="cpu")
        norm_path = path.with_name(path.stem + ".obsnorm.npz")
        normalizer = ObsNormalizer.from_arrays(dict(np.load(norm_path))) if norm_path.is_file() else None
        configs = [p / "config.json" for p in (path.parent, path.parent.parent) if (p / "config.json").is_file()]
        run_config = json.loads(configs[0].read_text()) if configs else {}
        actor = _SB3Actor(model)
        return LoadedPolicy(
            actor=actor,
            normalizer=normalizer,
            action_mode=run_config.get("action_mode", "residual"),
            deterministic=deterministic,
            log_std=model.policy.log_std.detach().numpy(),
            seed=seed,
            env_version=int(run_config.get("env_version", 0)),
        )
    raise ValueError(f"checkpoint: expected a .pt policy or an SB3 .zip checkpoint, got {path}")


def is_run_folder(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a :func:`train` run folder (which ``zerohoi train`` resumes)."""
    return (Path(path) / "config.json").is_file() and (Path(path) / "curve.json").is_file()


def policy_steps(path: str | os.PathLike) -> int | None:
    """The env steps a policy-only file (``.pt``) was saved at, from its JSON record."""
    try:
        return int(json.loads(Path(path).with_suffix(".json").read_text())["num_timesteps"])
    except (OSError, ValueError, KeyError):
        return None


def has_checkpoint(path: str | os.PathLike) -> bool:
    """Whether the run folder ``path`` holds a saved checkpoint to resume from (and its policy files)."""
    path = Path(path)
    return is_run_folder(path) and (path / "checkpoints" / "last.zip").is_file() and (path / "last.pt").is_file()


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises KeyboardInterrupt, as Ctrl-C does, so that a run stopped by
    ``kill`` (a job scheduler, a timeout) saves its checkpoint and cleans up instead of dying where it
    stands. Outside the main thread (where no handler can be set) the block changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """The policy file of ``ppo:PATH``: the file itself, or a run folder's ``best.pt``."""
    path = Path(path)
    if path.is_dir():
        if (path / "best.pt").is_file():
            return path / "best.pt"
        what = "a run folder with no best.pt yet" if is_run_folder(path) else "a folder, not a zerohoi train run (no best.pt)"
        raise FileNotFoundError(f"checkpoint: {path}: {what}")
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint: {path}: no such file or run folder")
    return path


def policy_task(path: str | os.PathLike) -> str | None:
    """The task a policy file was trained on, from its record (``.pt``: its JSON; ``.zip``: the run's
    ``curve.json``), as a task name; None when nothing records it."""
    path = Path(path)
    records = [path.with_suffix(".json")] if path.suffix == ".pt" else [p / "curve.json" for p in (path.parent, path.parent.parent)]
    for record in records:
        if record.is_file():
            try:
                data = json.loads(record.read_text())
            except (OSError, json.JSONDecodeError):
                return None
            task = (data.get("record") or {}).get("task") if path.suffix == ".pt" else data.get("task")
            # train() records the --task as given: a name or a bundle folder, which is named by the task
            return Path(task).name if isinstance(task, str) and task else None
    return None


class _SB3Actor:
    """The mean action of an SB3 policy as a torch callable."""

    def __init__(self, model):
        self.policy = model.policy

    def __call__(self, x):
        features = self.policy.extract_features(x, self.policy.pi_features_extractor)
        return self.policy.action_net(self.policy.mlp_extractor.forward_actor(features))


# --------------------------------------------------------------------------------- training
@dataclass
class TrainResult:
    out: Path
    num_timesteps: int
    wall_s: float
    curve: list[dict]
    best_path: Path
    last_path: Path
    trained_timesteps: int = 0
    """Steps trained by this call (0 when a resumed run had already reached ``timesteps``)."""


def _save_json(path: Path, data: Any) -> None:
    atomic_write_json(path, data)


def train(
    task: str,
    timesteps: int,
    out: str | os.PathLike,
    n_envs: int = 2,
    seed: int = 0,
    preset_name: str = "cpu",
    config: PPOConfig | None = None,
    checkpoint_every: int = 20_000,
    progress: bool = True,
    command: str | None = None,
    callback=None,
) -> TrainResult:
    """Train (or resume) PPO on ``task`` until ``timesteps`` env steps in total.

    Stopped by Ctrl-C or SIGTERM (KeyboardInterrupt), the run saves its checkpoint and re-raises;
    running again resumes from there. ``callback``: extra SB3 callback(s) run after the curve's.

    ``out`` receives ``config.json``, ``checkpoints/last.zip`` (+ ``last.obsnorm.npz``),
    ``best.pt``/``best.json`` (policy-only, best mean episode return so far), ``last.pt``,
    ``curve.json`` (one row per rollout: timesteps, wall seconds, mean episode return and length)
    and TensorBoard logs under ``tb/``. Running again with the same ``out`` resumes.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    if timesteps <= 0 or n_envs <= 0:
        raise ValueError(f"timesteps and n_envs: expected positive integers, got {timesteps} and {n_envs}")
    out = Path(out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    config_path = out / "config.json"
    if config_path.is_file():
        stored = json.loads(config_path.read_text())
        stored["net_arch"] = tuple(stored["net_arch"])
        if config is not None and asdict(config) != asdict(PPOConfig(**stored)):
            raise ValueError(f"out: {out} holds a run with another configuration; use a new --out")
        config = PPOConfig(**stored)
    config = (config or PRESETS[preset_name]).validate()
    _save_json(config_path, {**asdict(config), "net_arch": list(config.net_arch)})
    curve_path = out / "curve.json"
    state = (
        json.loads(curve_path.read_text())
        if curve_path.is_file()
        else {"task": task, "seed": seed, "rows": [], "wall_s": 0.0, "best_return": None}
    )
    if command:
        state.setdefault("commands", []).append(command)

    last_zip = out / "checkpoints" / "last.zip"
    venv = make_vec_env(task, config, n_envs, seed + len(state["rows"]))
    obs_dim = venv.observation_space.shape[0]
    normalizer = None
    if config.normalize_obs:
        norm_file = out / "checkpoints" / "last.obsnorm.npz"
        normalizer = (
            ObsNormalizer.from_arrays(dict(np.load(norm_file))) if norm_file.is_file() and last_zip.is_file() else ObsNormalizer(obs_dim)
        )
    wrapped = normalizing_wrapper(venv, normalizer)
    if last_zip.is_file():
        model = PPO.load(last_zip, env=wrapped, device="cpu", tensorboard_log=str(out / "tb"))
        if not config.learn_std:
            model.policy.log_std.requires_grad_(False)
    else:
        model = new_model(wrapped, config, seed, str(out / "tb"))
    start_wall = time.perf_counter()
    wall_before = float(state["wall_s"])

    def save_all(tag_best: bool) -> None:
        model.save(last_zip.with_suffix(".tmp.zip"))
        os.replace(last_zip.with_suffix(".tmp.zip"), last_zip)
        if normalizer is not None:
            atomic_write_bytes(out / "checkpoints" / "last.obsnorm.npz", write_npz_bytes(normalizer.arrays()))
        record = {"task": task, "timesteps": int(model.num_timesteps), "wall_s": state["wall_s"]}
        export_policy(model, normalizer, out / "last.pt", config, record)
        if tag_best:
            export_policy(model, normalizer, out / "best.pt", config, {**record, "best_return": state["best_return"]})
        _save_json(curve_path, state)

    class _Curve(BaseCallback):
        def __init__(self):
            super().__init__()
            self.last_save = model.num_timesteps

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            infos = list(self.model.ep_info_buffer)
            state["wall_s"] = wall_before + time.perf_counter() - start_wall
            row = {"timesteps": int(self.model.num_timesteps), "wall_s": round(state["wall_s"], 2)}
            better = False
            if infos:
                row["ep_return_mean"] = float(np.mean([e["r"] for e in infos]))
                row["ep_len_mean"] = float(np.mean([e["l"] for e in infos]))
                better = state["best_return"] is None or row["ep_return_mean"] > state["best_return"]
                if better:
                    state["best_return"] = row["ep_return_mean"]
            state["rows"].append(row)
            if better or self.model.num_timesteps - self.last_save >= checkpoint_every:
                save_all(tag_best=better)
                self.last_save = self.model.num_timesteps

    start_timesteps = int(model.num_timesteps)
    remaining = timesteps - start_timesteps
    callbacks = [_Curve()] + ([] if callback is None else list(callback) if isinstance(callback, (list, tuple)) else [callback])
    try:
        with sigterm_as_interrupt():
            try:
                if remaining > 0:
                    model.learn(
                        total_timesteps=remaining, callback=callbacks, reset_num_timesteps=False, progress_bar=progress, tb_log_name="ppo"
                    )
                state["wall_s"] = wall_before + time.perf_counter() - start_wall
                save_all(tag_best=not (out / "best.pt").is_file())
            except KeyboardInterrupt:
                # Keep what was learnt since the last checkpoint; resuming continues from here.
                # (Every file is written atomically, so a stop during an earlier save leaves no
                # half-written file; this save brings them all to the same step.)
                state["wall_s"] = wall_before + time.perf_counter() - start_wall
                save_all(tag_best=not (out / "best.pt").is_file())
                raise
    finally:
        venv.close()
    return TrainResult(
        out=out,
        num_timesteps=int(model.num_timesteps),
        wall_s=state["wall_s"],
        curve=state["rows"],
        best_path=out / "best.pt",
        last_path=out / "last.pt",
        trained_timesteps=int(model.num_timesteps) - start_timesteps,
    )
