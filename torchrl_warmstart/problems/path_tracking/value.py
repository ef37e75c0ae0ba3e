"""A value head for path tracking: the cost the expert attains at a state, as a stop target.

The per-state stop rule :class:`~torchrl_warmstart.mpc.stop.NearTarget` ends a solve when
its cost is within ``(1 + rel_tol)`` of the cost attainable at the state. This module
predicts that cost: a small MLP maps the state's observation (the env's own
``[xte, heading_error, v, last_steer, last_throttle, lookahead points]``, recomputed from
the MPC query) to ``log(cost + offset)``, trained with a pinball (quantile) loss on the
expert's costs (the problem's expert: zeros start, cap 400, no stop rule) at states that
the MPC visits in closed loop on the TRAINING tracks. The quantile sets how reachable the
target is: at ``quantile = 0.8`` the expert itself reaches the predicted cost at about 80%
of the states.

Command line (collects the data, fits, saves; the path goes into
``solver.stop.value_head``)::

    python -m torchrl_warmstart.fit_value_head --out assets/value_heads/f1_cobyla.pt
"""
from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from torch import nn

from torchrl_warmstart.infra.io import atomic_write_bytes
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems.calibration import closed_loop_queries

__all__ = ["query_observation", "ValueHead", "fit_value_head", "save_value_head",
           "load_value_head", "collect_value_data", "main"]

log = get_logger(__name__)

#: default training scenes: the three training tracks and the shipped generated ones
VALUE_TRACKS = ("Zandvoort", "Sochi", "Hockenheim", "generated_0", "generated_1", "generated_2")


def query_observation(query, lookahead_points: int = 10, lookahead_spacing: float = 0.5) -> np.ndarray:
    """The env's observation at a :class:`~torchrl_warmstart.mpc.PathTrackingQuery` (float32).

    Same layout and values as :class:`~torchrl_warmstart.envs.PathTrackingEnv`'s
    ``"observation"`` at that state and last control.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> t = generate_track(0)
        >>> query_observation(PathTrackingQuery(t, np.r_[t.pose_at(0.0), 3.0], np.zeros(2))).shape
        (25,)
    """
    track = query.track
    x, y, yaw, v = (float(a) for a in query.state)
    f = track.frame(np.asarray(query.state, dtype=np.float64), hint=query.segment)
    s_ahead = f.s + lookahead_spacing * np.arange(1, lookahead_points + 1)
    pts = track.points_at(s_ahead) - np.array([x, y])
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.c_[c * pts[:, 0] + s * pts[:, 1], -s * pts[:, 0] + c * pts[:, 1]]
    lu = np.asarray(query.last_control, dtype=np.float64)
    return np.concatenate([[f.xte, f.heading_error, v, lu[0], lu[1]], local.ravel()]).astype(np.float32)


class ValueHead(nn.Module):
    """``observation -> log(cost + offset)``: an MLP with input standardization.

    Calling the module on a query (:meth:`target`) returns the predicted cost itself, so an
    instance is the ``target_fn`` of :class:`~torchrl_warmstart.mpc.targeted.StopTargetSolver`.
    Inference runs on a float32 numpy copy of the weights (tens of microseconds).

    Args:
        obs_dim: observation length.
        hidden: hidden layer widths.
        offset: added to the cost before the log (keeps near-zero costs finite).
        lookahead_points, lookahead_spacing: the observation's lookahead (the env's).
        quantile: the pinball-loss quantile it was trained for (documentation).

    Examples:
        >>> head = ValueHead(25, hidden=(16,))
        >>> head(torch.zeros(3, 25)).shape
        torch.Size([3])
    """

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (64, 64), offset: float = 0.01,
                 lookahead_points: int = 10, lookahead_spacing: float = 0.5,
                 quantile: float = 0.5) -> None:
        super().__init__()
        self.config = dict(obs_dim=int(obs_dim), hidden=[int(h) for h in hidden],
                           offset=float(offset), lookahead_points=int(lookahead_points),
                           lookahead_spacing=float(lookahead_spacing), quantile=float(quantile))
        layers: list[nn.Module] = []
        d = int(obs_dim)
        for h in hidden:
            layers += [nn.Linear(d, int(h)), nn.ReLU()]
            d = int(h)
        layers.append(nn.Linear(d, 1))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("mean", torch.zeros(int(obs_dim)))
        self.register_buffer("std", torch.ones(int(obs_dim)))
        self._np = None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Predicted ``log(cost + offset)``, shape ``obs.shape[:-1]``."""
        return self.mlp((obs - self.mean) / self.std).squeeze(-1)

    def _numpy(self):
        if self._np is None:
            lin = [m for m in self.mlp if isinstance(m, nn.Linear)]
            self._np = ([(m.weight.detach().numpy().T.astype(np.float32).copy(),
                          m.bias.detach().numpy().astype(np.float32).copy()) for m in lin],
                        self.mean.numpy().astype(np.float32), (1.0 / self.std.numpy()).astype(np.float32))
        return self._np

    def predict_cost(self, obs: np.ndarray) -> np.ndarray:
        """Predicted cost (not its log) for ``(..., obs_dim)`` observations (numpy)."""
        layers, mean, inv_std = self._numpy()
        h = (np.asarray(obs, dtype=np.float32) - mean) * inv_std
        for i, (w, b) in enumerate(layers):
            h = h @ w + b
            if i < len(layers) - 1:
                np.maximum(h, 0.0, out=h)
        return np.exp(h[..., 0].astype(np.float64)) - self.config["offset"]

    def target(self, query) -> float:
        """The predicted attainable cost at ``query``'s state (>= 0)."""
        obs = query_observation(query, self.config["lookahead_points"], self.config["lookahead_spacing"])
        return max(float(self.predict_cost(obs)), 0.0)



def fit_value_head(obs: np.ndarray, cost: np.ndarray, quantile: float = 0.5,
                   hidden: Sequence[int] = (64, 64), offset: float = 0.01, epochs: int = 300,
                   lr: float = 3e-3, weight_decay: float = 1e-4, seed: int = 0,
                   val_fraction: float = 0.2, **config) -> tuple[ValueHead, dict]:
    """Fits a :class:`ValueHead` by the pinball loss at ``quantile`` on ``log(cost + offset)``.

    Full-batch Adam; the held-out share ``val_fraction`` (a seeded random split) reports
    the fit: the pinball loss and the share of held-out states whose expert cost is at or
    below the prediction (``val_coverage``, ~``quantile`` when the head is calibrated).

    Returns:
        ``(head, report)``.

    Examples:
        >>> rng = np.random.default_rng(0)
        >>> x = rng.normal(size=(400, 3)).astype(np.float32)
        >>> head, rep = fit_value_head(x, np.exp(x[:, 0]), hidden=(16,), epochs=200)
        >>> rep["val_corr"] > 0.9
        True
    """
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must be in (0, 1), got {quantile}")
    obs = np.asarray(obs, dtype=np.float32)
    cost = np.asarray(cost, dtype=np.float64)
    ok = np.isfinite(cost) & np.isfinite(obs).all(axis=1)
    obs, cost = obs[ok], cost[ok]
    if len(cost) < 10:
        raise ValueError(f"need at least 10 finite (observation, cost) pairs, got {len(cost)}")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(cost))
    n_val = int(round(val_fraction * len(cost)))
    val, tr = perm[:n_val], perm[n_val:]
    y = np.log(np.maximum(cost, 0.0) + offset).astype(np.float32)
    head = ValueHead(obs.shape[1], hidden=hidden, offset=offset, quantile=quantile, **config)
    xt, yt = torch.as_tensor(obs[tr]), torch.as_tensor(y[tr])
    head.mean.copy_(xt.mean(0))
    head.std.copy_(xt.std(0).clamp_min(1e-6))
    opt = torch.optim.Adam(head.parameters(), lr=lr, weight_decay=weight_decay)

    def pinball(pred, target):
        d = target - pred
        return torch.maximum(quantile * d, (quantile - 1.0) * d).mean()

    for _ in range(int(epochs)):
        opt.zero_grad()
        loss = pinball(head(xt), yt)
        loss.backward()
        opt.step()
    head.eval()
    report = {"n_train": int(len(tr)), "n_val": int(n_val), "quantile": float(quantile),
              "train_loss": float(loss.detach())}
    if n_val:
        with torch.no_grad():
            pv = head(torch.as_tensor(obs[val])).numpy()
        report.update(val_loss=float(np.mean(np.maximum(quantile * (y[val] - pv), (quantile - 1) * (y[val] - pv)))),
                      val_coverage=float(np.mean(y[val] <= pv)),
                      val_corr=float(np.corrcoef(pv, y[val])[0, 1]))
    head._np = None
    return head, report


def save_value_head(head: ValueHead, path: str | Path, report: dict | None = None) -> Path:
    """Writes ``{"config", "state_dict", "report"}`` atomically (``torch.save``)."""
    buf = io.BytesIO()
    torch.save({"config": head.config, "state_dict": head.state_dict(), "report": report or {}}, buf)
    return atomic_write_bytes(path, buf.getvalue())


def _reason(err: BaseException) -> str:
    """``Type: first line of the message`` (at most 200 characters)."""
    text = str(err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0][:200]}" if text else type(err).__name__


def load_value_head(path: str | Path) -> ValueHead:
    """Loads a head written by :func:`save_value_head`.

    Raises:
        ConfigError: the file is missing, damaged (truncated, random bytes, non-finite
            weights) or not a value head, naming the file and the fix.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise ConfigError(f"value head {p} not found; fit one with `python -m "
                          "torchrl_warmstart.fit_value_head --out PATH` and set "
                          "solver.stop.value_head=PATH")
    refit = ("refit it with `python -m torchrl_warmstart.fit_value_head --out PATH` (or copy "
             "an intact one) and set solver.stop.value_head=PATH")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - truncated / random bytes fail in many ways
        raise ConfigError(f"value head {p} is corrupt or not a torch file ({_reason(err)}); "
                          f"{refit}") from err
    if not isinstance(blob, dict) or "config" not in blob or "state_dict" not in blob:
        raise ConfigError(f"{p} is not a value head (no config / state_dict); {refit}")
    try:
        c = dict(blob["config"])
        head = ValueHead(c.pop("obs_dim"), **c)
        head.load_state_dict(blob["state_dict"])
    except Exception as err:  # noqa: BLE001 - a damaged config or state dict
        raise ConfigError(f"value head {p} does not fit its own config ({_reason(err)}); "
                          f"{refit}") from err
    if not all(torch.isfinite(v).all() for v in head.state_dict().values()
               if v.is_floating_point()):
        raise ConfigError(f"value head {p} has non-finite (NaN/inf) weights; {refit}")
    head.eval()
    return head


def collect_value_data(problem, tracks: Sequence[str], states_per_track: int, seed: int = 0,
                       budget: int = 100, stop_rule: dict | None = None
                       ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``(observations, expert costs, track of each)`` at states of closed-loop laps.

    A cap-``budget`` MPC with the previous-solution start (the problem's solver with the
    ``stop_rule`` given, e.g. ``conf/solver/stop/cost.yaml``'s, so that the data does not
    depend on the rule being fitted) laps each track once (plant noise seeded); at
    ``states_per_track`` of its steps (evenly spaced) the problem's expert solves from
    zeros and its cost is the label.
    """
    driver = problem.make_solver(budget=budget, portfolio=None, portfolio_guard=None,
                                 stop=stop_rule)
    expert = problem.make_expert()
    e = problem.env_cfg
    lp, sp = int(e["lookahead_points"]), float(e["lookahead_spacing"])
    obs_all, cost_all, names = [], [], []
    for name, track in zip(tracks, problem.load_scenes(list(tracks))):
        env = problem.make_plant([track], seed=seed)
        queries, _ = closed_loop_queries(env, driver, states_per_track)
        zeros = np.zeros((expert.horizon, expert.control_dim))
        for q in queries:
            obs_all.append(query_observation(q, lp, sp))
            cost_all.append(expert.solve(q, zeros).cost)
            names.append(name)
        log.info("%s: %d expert labels", name, len(queries))
    return np.asarray(obs_all, dtype=np.float32), np.asarray(cost_all), names
