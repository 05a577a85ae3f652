"""PhaseACT: the phase-aware imitation policy of DAISS (paper, "Phase-aware Imitation Learning").

An action-chunking transformer (ACT, https://huggingface.co/papers/2304.13705) with

* three input pathways: one *shared* CNN for the external cameras, a *dedicated* CNN for the
  one-channel ultrasound B-mode image, and MLP encoders for the proprioception and the plan;
* the live phase id as a learned embedding added to every query of the transformer decoder;
* a *dynamic mask loss*: each step of the predicted chunk is weighted by
  ``phase_loss_weights[phase of that step's frame]``, padded steps by 0;
* *dual decoupled heads*: the probe head predicts the ``probe.*`` action dims, the needle head
  the ``needle.*`` dims;
* a motion-history token: each tool tip's displacement over the last ``history_offsets``
  frames (mm per frame), which tells a sweep going out from one coming back;
* optionally a phase head that predicts the phase from the observation alone and reports
  when it disagrees with the tracker's phase.

Other frames. LeRobot's batch carries the observation of the chunk's first frame only, so
the phase of step ``k`` and the tool positions ``k`` frames back are looked up by frame
index in tables the policy reads once from the training dataset (`frame_tables`;
``make_policy`` passes the dataset metadata). At inference the policy keeps the past tool
positions itself (reset with the episode).
"""

from __future__ import annotations

import contextvars
import logging
from collections import deque

import torch
import torch.nn.functional as F
import torchvision
from lerobot.policies.act.modeling_act import ACTTemporalEnsembler
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn
from torchvision.models._utils import IntermediateLayerGetter
from torchvision.ops.misc import FrozenBatchNorm2d

from lerobot_daiss.features import PHASE_NAME
from lerobot_daiss.phases import N_PHASES, Phase
from lerobot_daiss.policies.input_check import check_inputs

from .configuration_phase_act import NEEDLE_PREFIX, PLAN_PREFIX, PROBE_PREFIX, PhaseACTConfig
from .frame_tables import (
    FrameTables,
    frame_tables_from_dataset,
    read_frame_columns,
    relative_action_stats,
)
from .processor_phase_act import OBS_PHASE, OBS_RAW_POSITIONS, TOOL_POSITION_NAMES

logger = logging.getLogger(__name__)

ACTION_IS_PAD = "action_is_pad"
PLAN_FROM_TOOLS_SCALE = 100.0
"""Per metre: the plan-from-tool offsets enter the plan token in units of 10 mm."""
_LOADING_CHECKPOINT = contextvars.ContextVar("phase_act_loading_checkpoint", default=False)
"""Set while `from_pretrained` builds the policy: the checkpoint supersedes backbone files."""


def sinusoidal_2d(height: int, width: int, dim: int, device: torch.device) -> Tensor:
    """Fixed 2-D sine/cosine position codes of a feature map, ``(height * width, dim)``."""
    quarter = dim // 4
    freq = 1.0 / 10000 ** (torch.arange(quarter, device=device) / quarter)
    y = torch.arange(height, device=device)[:, None] * freq  # (H, q)
    x = torch.arange(width, device=device)[:, None] * freq  # (W, q)
    code = torch.cat(
        [
            y.sin()[:, None].expand(-1, width, -1),
            y.cos()[:, None].expand(-1, width, -1),
            x.sin()[None].expand(height, -1, -1),
            x.cos()[None].expand(height, -1, -1),
        ],
        dim=-1,
    )
    return code.reshape(height * width, 4 * quarter)


class ImageEncoder(nn.Module):
    """A CNN trunk returning a feature map: the small from-scratch CNN or a torchvision ResNet.

    ``small_cnn`` is one stride-2 conv per stage (the first with ``stem_kernel``), each later
    stage followed by a stride-1 conv, with GroupNorm (robust to small batches) and ReLU.
    A ResNet trains its BatchNorm from scratch, or keeps it frozen (as ACT does) when its
    weights come from ``pretrained_path``, a local ``state_dict`` file.
    """

    def __init__(
        self,
        config: PhaseACTConfig,
        in_channels: int,
        stem_kernel: int,
        pretrained_path: str | None = None,
    ):
        super().__init__()
        if config.vision_backbone == "small_cnn":
            layers, c_in = [], in_channels
            for i, c in enumerate(config.cnn_channels):
                k = stem_kernel if i == 0 else 3
                layers += [nn.Conv2d(c_in, c, k, stride=2, padding=k // 2, bias=False)]
                layers += [nn.GroupNorm(8, c), nn.ReLU(inplace=True)]
                if i > 0:
                    layers += [nn.Conv2d(c, c, 3, padding=1, bias=False)]
                    layers += [nn.GroupNorm(8, c), nn.ReLU(inplace=True)]
                c_in = c
            self.body = nn.Sequential(*layers)
            self.out_channels = c_in
        else:
            norm = FrozenBatchNorm2d if pretrained_path else nn.BatchNorm2d
            net = getattr(torchvision.models, config.vision_backbone)(weights=None, norm_layer=norm)
            if in_channels != 3:
                net.conv1 = nn.Conv2d(in_channels, 64, 7, stride=2, padding=3, bias=False)
            self.body = IntermediateLayerGetter(net, return_layers={"layer4": "out"})
            self.out_channels = net.fc.in_features
        if pretrained_path and not _LOADING_CHECKPOINT.get():
            self.load_file(pretrained_path)

    def forward(self, x: Tensor) -> Tensor:
        out = self.body(x)
        return out["out"] if isinstance(out, dict) else out

    def load_file(self, path: str) -> None:
        """Load a local ``state_dict`` file into the trunk (a 3-channel first conv is summed
        over colour channels for a one-channel trunk); missing weights are an error."""
        state = torch.load(path, map_location="cpu", weights_only=True)
        own = self.body.state_dict()
        for key, value in state.items():
            if key in own and value.ndim == 4 and value.shape[1] == 3 and own[key].shape[1] == 1:
                state[key] = value.sum(dim=1, keepdim=True)
        missing, _ = self.body.load_state_dict(state, strict=False)
        if missing:
            raise ValueError(
                f"backbone file {path} lacks {len(missing)} weights, e.g. {missing[:3]}"
            )


def _mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, d_out))


def _encoder(config: PhaseACTConfig, n_layers: int) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(
        config.dim_model,
        config.n_heads,
        config.dim_feedforward,
        config.dropout,
        activation=config.feedforward_activation,
        batch_first=True,
        norm_first=config.pre_norm,
    )
    norm = nn.LayerNorm(config.dim_model) if config.pre_norm else None
    return nn.TransformerEncoder(layer, n_layers, norm=norm, enable_nested_tensor=False)


class PhaseACT(nn.Module):
    """The network; `PhaseACTPolicy` wraps it with losses, queues and checks.

    Encoder tokens: [latent, proprioception, plan, (motion history), camera feature cells…,
    ultrasound cells…];
    decoder queries: phase embedding + learned step position, one per chunk step.
    """

    def __init__(self, config: PhaseACTConfig):
        super().__init__()
        self.config = config
        dim = config.dim_model
        names = config.state_names
        plan = [i for i, n in enumerate(names) if n.startswith(PLAN_PREFIX)]
        proprio = [i for i, n in enumerate(names) if n != PHASE_NAME and i not in plan]
        actions = config.action_names
        probe = [i for i, n in enumerate(actions) if n.startswith(PROBE_PREFIX)]
        needle = [i for i, n in enumerate(actions) if n.startswith(NEEDLE_PREFIX)]
        for name, idx in (
            ("proprio", proprio),
            ("plan", plan),
            ("probe", probe),
            ("needle", needle),
        ):
            self.register_buffer(f"{name}_idx", torch.tensor(idx), persistent=False)
        # Head outputs are [probe…, needle…]; this puts them back in dataset action order.
        head_to_action = torch.argsort(torch.tensor(probe + needle))
        self.register_buffer("head_to_action", head_to_action, persistent=False)

        self.camera_keys = config.camera_keys
        if self.camera_keys:
            self.camera_encoder = ImageEncoder(
                config, 3, stem_kernel=3, pretrained_path=config.pretrained_backbone_path
            )
            self.camera_proj = nn.Conv2d(self.camera_encoder.out_channels, dim, 1)
        # A wider stem averages speckle in the B-mode image.
        self.ultrasound_encoder = ImageEncoder(
            config, 1, stem_kernel=7, pretrained_path=config.pretrained_ultrasound_backbone_path
        )
        self.ultrasound_proj = nn.Conv2d(self.ultrasound_encoder.out_channels, dim, 1)
        # Which image a feature cell comes from (the camera encoder is shared).
        self.source_embed = nn.Embedding(len(self.camera_keys) + 1, dim)

        self.proprio_encoder = _mlp(len(proprio), dim, dim)
        # The plan token sees the plan, its entry and target from the probe tip (FR3 base),
        # and its entry, target and direction from the needle tip (Panda base).
        transform = torch.tensor(config.fr3_T_panda, dtype=torch.float32)
        self.register_buffer("panda_R_fr3", transform[:3, :3].T.contiguous(), persistent=False)
        self.register_buffer("fr3_p_panda", transform[:3, 3].contiguous(), persistent=False)
        self.plan_encoder = _mlp(len(plan) + 15, dim, dim)
        self.latent_proj = nn.Linear(config.latent_dim, dim)
        n_history = len(config.history_offsets) * len(TOOL_POSITION_NAMES)
        self.history_encoder = _mlp(n_history, dim, dim) if n_history else None
        self.token_embed = nn.Embedding(3 + bool(n_history), dim)
        self.encoder = _encoder(config, config.n_encoder_layers)

        self.phase_embed = nn.Embedding(N_PHASES, dim)
        self.query_embed = nn.Embedding(config.chunk_size, dim)
        decoder_layer = nn.TransformerDecoderLayer(
            dim,
            config.n_heads,
            config.dim_feedforward,
            config.dropout,
            activation=config.feedforward_activation,
            batch_first=True,
            norm_first=config.pre_norm,
        )
        self.decoder = nn.TransformerDecoder(
            decoder_layer, config.n_decoder_layers, norm=nn.LayerNorm(dim)
        )
        self.probe_head = _mlp(dim, dim, len(probe))
        self.needle_head = _mlp(dim, dim, len(needle))

        if config.use_vae:
            self.vae_cls = nn.Parameter(torch.zeros(1, 1, dim))
            self.vae_state_proj = nn.Linear(len(proprio), dim)
            self.vae_action_proj = nn.Linear(len(actions), dim)
            self.vae_pos = nn.Embedding(config.chunk_size + 2, dim)
            self.vae_encoder = _encoder(config, config.n_vae_encoder_layers)
            self.vae_out = nn.Linear(dim, 2 * config.latent_dim)
        if config.use_phase_head:
            self.phase_head = nn.Linear(dim, N_PHASES)

    def _plan_from_tools(self, raw: Tensor) -> Tensor:
        """From the raw positions (probe tip, needle tip, entry, target; m): entry and target
        minus the probe tip (FR3 base), entry and target minus the needle tip and the unit
        insertion direction (Panda base); offsets in units of 10 mm. (B, 15)"""
        probe, needle, plan = raw[:, :3], raw[:, 3:6], raw[:, 6:12].reshape(-1, 2, 3)
        in_panda = (plan - self.fr3_p_panda) @ self.panda_R_fr3.T  # (B, 2, 3)
        direction = in_panda[:, 1] - in_panda[:, 0]
        direction = direction / direction.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        return torch.cat(
            [
                (plan - probe[:, None]).flatten(1) * PLAN_FROM_TOOLS_SCALE,
                (in_panda - needle[:, None]).flatten(1) * PLAN_FROM_TOOLS_SCALE,
                direction,
            ],
            dim=-1,
        )

    def _latent(self, proprio: Tensor, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        """CVAE posterior from [cls, state, action chunk]; returns (sample, mu, 2·log σ)."""
        actions = batch[ACTION]
        tokens = torch.cat(
            [
                self.vae_cls.expand(actions.shape[0], -1, -1),
                self.vae_state_proj(proprio)[:, None],
                self.vae_action_proj(actions),
            ],
            dim=1,
        )
        tokens = tokens + self.vae_pos.weight[: tokens.shape[1]]
        pad = F.pad(batch[ACTION_IS_PAD], (2, 0), value=False)
        params = self.vae_out(self.vae_encoder(tokens, src_key_padding_mask=pad)[:, 0])
        mu, log_sigma_x2 = params.chunk(2, dim=-1)
        return mu + (0.5 * log_sigma_x2).exp() * torch.randn_like(mu), mu, log_sigma_x2

    def _image_tokens(
        self, encoder: ImageEncoder, proj: nn.Conv2d, images: Tensor, sources: Tensor, batch: int
    ) -> Tensor:
        """Feature cells of ``len(sources)`` images stacked on the batch axis, ``(B, n·h·w, D)``."""
        fmap = proj(encoder(images))
        _, dim, h, w = fmap.shape
        cells = fmap.flatten(2).transpose(1, 2) + sinusoidal_2d(h, w, dim, fmap.device)
        cells = (
            cells.view(len(sources), batch, h * w, dim) + self.source_embed(sources)[:, None, None]
        )
        return cells.transpose(0, 1).reshape(batch, -1, dim)

    def forward(
        self, batch: dict[str, Tensor], phase: Tensor, history: Tensor | None = None
    ) -> dict[str, Tensor | None]:
        """Predict a chunk. ``batch`` is normalized, with the raw positions of the
        pre-processor's `RawPositionsStep`; ``phase`` holds the live phase ids (B,);
        ``history`` the tool-tip motion (B, offsets·6), mm per frame."""
        plan_from_tools = self._plan_from_tools(batch[OBS_RAW_POSITIONS])
        state = batch[OBS_STATE]
        bsz = state.shape[0]
        proprio = state.index_select(-1, self.proprio_idx)
        if self.config.use_vae and self.training:
            latent, mu, log_sigma_x2 = self._latent(proprio, batch)
        else:
            latent = state.new_zeros(bsz, self.config.latent_dim)
            mu = log_sigma_x2 = None

        vectors = [
            self.latent_proj(latent),
            self.proprio_encoder(proprio),
            self.plan_encoder(
                torch.cat([state.index_select(-1, self.plan_idx), plan_from_tools], dim=-1)
            ),
        ]
        if self.history_encoder is not None:
            vectors.append(self.history_encoder(history))
        tokens = torch.stack(vectors, dim=1)
        tokens = [tokens + self.token_embed.weight]
        n_cams = len(self.camera_keys)
        if n_cams:
            images = torch.cat([batch[k] for k in self.camera_keys])
            sources = torch.arange(n_cams, device=state.device)
            tokens.append(
                self._image_tokens(self.camera_encoder, self.camera_proj, images, sources, bsz)
            )
        ch = self.config.ultrasound_channel
        ultrasound = batch[self.config.ultrasound_key][:, ch : ch + 1]
        if self.config.ultrasound_downsample > 1:
            ultrasound = F.avg_pool2d(ultrasound, self.config.ultrasound_downsample)
        sources = torch.full((1,), n_cams, device=state.device)
        tokens.append(
            self._image_tokens(
                self.ultrasound_encoder, self.ultrasound_proj, ultrasound, sources, bsz
            )
        )
        memory = self.encoder(torch.cat(tokens, dim=1))

        queries = self.phase_embed(phase)[:, None] + self.query_embed.weight
        hidden = self.decoder(queries, memory)
        probe, needle = self.probe_head(hidden), self.needle_head(hidden)
        phase_logits = None
        if self.config.use_phase_head:
            # The latent token (0) is left out: in training it encodes the target actions.
            phase_logits = self.phase_head(memory[:, 1:].mean(1))
        return {
            "actions": torch.cat([probe, needle], dim=-1).index_select(-1, self.head_to_action),
            "probe": probe,
            "needle": needle,
            "mu": mu,
            "log_sigma_x2": log_sigma_x2,
            "phase_logits": phase_logits,
        }


class PhaseACTPolicy(PreTrainedPolicy):
    """Phase-aware ACT for DAISS (see the module docstring)."""

    config_class = PhaseACTConfig
    name = "phase_act"

    def __init__(self, config: PhaseACTConfig, dataset_meta=None, **kwargs):
        """``dataset_meta`` (passed by ``make_policy``) supplies the per-frame phases."""
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.model = PhaseACT(config)
        weights = torch.tensor(config.phase_loss_weights, dtype=torch.float32)
        self.register_buffer("phase_loss_weights", weights, persistent=False)
        self._tables: FrameTables | None = None
        if dataset_meta is not None:
            columns = read_frame_columns(dataset_meta)  # one pass over the parquet files
            self.set_frame_tables(
                frame_tables_from_dataset(dataset_meta, config.state_names, columns=columns)
            )
            if config.use_relative_actions and config.relative_action_stats is None:
                config.relative_action_stats = relative_action_stats(
                    dataset_meta, config.chunk_size, config.relative_exclude_joints, columns
                )
        self._input_keys = [OBS_STATE, *config.image_features]
        if config.temporal_ensemble_coeff is not None:
            self.temporal_ensembler = ACTTemporalEnsembler(
                config.temporal_ensemble_coeff, config.chunk_size
            )
        self.reset()

    @classmethod
    def from_pretrained(cls, *args, **kwargs):
        """LeRobot's loader; backbone files named in the config are not read (the checkpoint
        holds the weights), so a checkpoint loads where those files do not exist."""
        token = _LOADING_CHECKPOINT.set(True)
        try:
            return super().from_pretrained(*args, **kwargs)
        finally:
            _LOADING_CHECKPOINT.reset(token)

    def set_frame_tables(self, tables: FrameTables) -> None:
        """Set the per-frame tables of the training dataset (`frame_tables`)."""
        self._tables = FrameTables(*(t.to("cpu") for t in tables))

    def get_optim_params(self) -> list[dict]:
        backbone = ("model.camera_encoder.", "model.ultrasound_encoder.")
        params = [(n, p) for n, p in self.named_parameters() if p.requires_grad]
        return [
            {"params": [p for n, p in params if not n.startswith(backbone)]},
            {
                "params": [p for n, p in params if n.startswith(backbone)],
                "lr": self.config.optimizer_lr_backbone,
            },
        ]

    def reset(self):
        """Clear the action queue / ensemble and the phase report (call at episode start)."""
        if self.config.temporal_ensemble_coeff is not None:
            self.temporal_ensembler.reset()
        self._action_queue = deque(maxlen=self.config.n_action_steps)
        self._inputs_checked = False
        offsets = self.config.history_offsets
        self._past_positions: deque[Tensor] = deque(maxlen=max(offsets, default=0) + 1)
        self._queue_phase: Tensor | None = None
        self.predicted_phase: Tensor | None = None
        self.phase_disagreement: Tensor | None = None

    def _motion(self, current: Tensor, past: list[Tensor]) -> Tensor:
        """Tool-tip displacement ``current − past[i]`` over ``history_offsets[i]`` frames, in
        mm per frame, concatenated ``(B, offsets·6)``."""
        offsets = self.config.history_offsets
        steps = [(current - p) * (1000.0 / k) for p, k in zip(past, offsets, strict=True)]
        return torch.cat(steps, dim=-1)

    def _history(self, batch: dict[str, Tensor]) -> Tensor | None:
        """Motion history of a training batch, from the dataset's tables (clamped at the
        episode's first frame, as at inference)."""
        if not self.config.history_offsets:
            return None
        tables = self._require_tables()
        index = batch["index"].to("cpu", torch.long)
        start = tables.episode_start[index]
        past = [
            tables.tool_positions[torch.maximum(index - k, start)].to(batch[OBS_STATE].device)
            for k in self.config.history_offsets
        ]
        return self._motion(self._tool_positions(batch), past)

    def _live_history(self, batch: dict[str, Tensor]) -> Tensor | None:
        """Motion history at inference: remembers this frame's tool positions, then compares
        them with those ``history_offsets`` frames back (the first frame before that)."""
        if not self.config.history_offsets:
            return None
        current = self._tool_positions(batch)
        if self._past_positions and self._past_positions[-1].shape != current.shape:
            self._past_positions.clear()  # another batch size: a new set of episodes
        self._past_positions.append(current)
        frames = list(self._past_positions)
        past = [frames[max(len(frames) - 1 - k, 0)] for k in self.config.history_offsets]
        return self._motion(current, past)

    def _tool_positions(self, batch: dict[str, Tensor]) -> Tensor:
        """The raw measured tool-tip positions ``probe.xyz, needle.xyz`` (m), (B, 6)."""
        self._require_raw_positions(batch)
        return batch[OBS_RAW_POSITIONS][:, : len(TOOL_POSITION_NAMES)]

    def _require_raw_positions(self, batch: dict[str, Tensor]) -> None:
        if OBS_RAW_POSITIONS not in batch:
            raise KeyError(
                f"'{OBS_RAW_POSITIONS}' missing from the batch: run it through the PhaseACT "
                "pre-processor (lerobot.policies.make_pre_post_processors)"
            )

    def _require_tables(self) -> FrameTables:
        if self._tables is None:
            raise RuntimeError(
                "PhaseACT's training needs per-frame tables of its dataset (phases of the chunk's "
                "steps, past tool positions): build the policy with `dataset_meta` (make_policy "
                "does) or call `set_frame_tables`"
            )
        return self._tables

    def _check_finite(self, batch: dict[str, Tensor], keys: list[str]) -> None:
        bad = [k for k in keys if not bool(torch.isfinite(batch[k]).all())]
        if bad:
            raise ValueError(f"PhaseACT got NaN or inf in {bad}; refusing to use this batch")

    def _live_phase(self, batch: dict[str, Tensor]) -> Tensor:
        """The tracker's phase ids (B,), written by the PhaseACT pre-processor."""
        if OBS_PHASE not in batch:
            raise KeyError(
                f"'{OBS_PHASE}' missing from the batch: run it through the PhaseACT pre-processor "
                "(lerobot.policies.make_pre_post_processors)"
            )
        phase = batch[OBS_PHASE].long()
        if not bool(((phase >= 0) & (phase < N_PHASES)).all()):
            raise ValueError(f"phase ids must be in 0..{N_PHASES - 1}, got {phase.tolist()}")
        return phase

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The normalized action chunk ``(B, chunk_size, action_dim)`` for the live phase."""
        self.eval()
        self._check_finite(batch, self._input_keys)
        phase = self._live_phase(batch)
        self._require_raw_positions(batch)
        history = kwargs.get("history")
        if history is None:
            history = self._live_history(batch)
        out = self.model(batch, phase, history)
        if out["phase_logits"] is not None:
            self._report_phase(out["phase_logits"].argmax(-1), phase)
        return out["actions"]

    def _report_phase(self, predicted: Tensor, tracker: Tensor) -> None:
        """Keep the phase head's guess; warn when it starts to disagree with the tracker."""
        disagree = predicted != tracker
        was_disagreeing = self.phase_disagreement is not None and bool(
            self.phase_disagreement.any()
        )
        if bool(disagree.any()) and not was_disagreeing:
            logger.warning(
                "PhaseACT phase head predicts %s, the tracker says %s",
                [Phase(int(p)).name for p in predicted],
                [Phase(int(p)).name for p in tracker],
            )
        self.predicted_phase, self.phase_disagreement = predicted, disagree

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """One action per call from the queued chunk.

        With absolute actions a phase change discards the queue (the next phase's chunk
        starts at once). With relative actions the chunk plays out: LeRobot's relative-action
        step re-anchors only when the queue has run dry, and it ran before this call, so a
        chunk predicted now would be added to the previous chunk's anchor, off by however
        far the tools moved since (up to ``n_action_steps`` frames of motion).
        """
        self.eval()
        if not self._inputs_checked:  # a checkpoint fed by another camera set / state layout
            shapes = {k: tuple(v.shape[1:]) for k, v in batch.items() if isinstance(v, Tensor)}
            check_inputs(self.config.read_features, shapes, source="this batch")
            self._inputs_checked = True
        history = self._live_history(batch)  # every frame, also while the queue serves
        if self.config.temporal_ensemble_coeff is not None:
            return self.temporal_ensembler.update(self.predict_action_chunk(batch, history=history))
        phase = self._live_phase(batch)
        replan = not self.config.use_relative_actions
        if replan and self._action_queue and not torch.equal(phase, self._queue_phase):
            self._action_queue.clear()
        if not self._action_queue:
            chunk = self.predict_action_chunk(batch, history=history)
            chunk = chunk[:, : self.config.n_action_steps]
            self._action_queue.extend(chunk.transpose(0, 1))
            self._queue_phase = phase.clone()
        return self._action_queue.popleft()

    def _step_phases(self, batch: dict[str, Tensor], phase: Tensor, n_steps: int) -> Tensor:
        """Phase id of the frame of every chunk step, (B, n_steps), from the per-frame lookup."""
        lookup = self._require_tables().phase
        frames = batch["index"].to("cpu", torch.long)[:, None] + torch.arange(n_steps)
        steps = lookup[frames.clamp(max=lookup.numel() - 1)]
        if not torch.equal(steps[:, 0], phase.cpu()):
            raise ValueError(
                "the per-frame phase lookup disagrees with the batch's live phase: it was built "
                "from another dataset"
            )
        # Steps past the episode end are padding (weight 0); any valid id will do there.
        return steps.clamp(min=0).to(phase.device)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Loss: phase-weighted L1 over valid chunk steps (+ KL, + phase-head CE).

        The action terms are normalized by the number of valid step·dims, not by the sum of
        weights, so a phase's weight scales exactly its own steps' loss and gradient.
        Logged: ``probe_loss`` + ``needle_loss`` = ``loss_<phase>`` summed = the weighted
        action loss; ``l1_loss`` is the unweighted mean, comparable to ACT's.
        ``reduction="none"`` returns the per-sample loss (for LeRobot's sample weighting).
        """
        self._check_finite(batch, [*self._input_keys, ACTION])
        if "index" not in batch:
            raise KeyError("PhaseACT's training needs the dataset frame 'index' in the batch")
        phase = self._live_phase(batch)
        self._require_raw_positions(batch)
        out = self.model(batch, phase, self._history(batch))
        target = batch[ACTION]
        valid = (~batch[ACTION_IS_PAD]).to(target.dtype)  # (B, S)
        step_phase = self._step_phases(batch, phase, target.shape[1])
        weights = self.phase_loss_weights[step_phase] * valid
        m = self.model
        err_probe = (out["probe"] - target.index_select(-1, m.probe_idx)).abs().sum(-1)
        err_needle = (out["needle"] - target.index_select(-1, m.needle_idx)).abs().sum(-1)
        err = err_probe + err_needle  # (B, S), summed over action dims
        n_dims = target.shape[-1]
        norm = valid.sum().clamp_min(1) * n_dims
        by_phase = torch.einsum("bs,bsp->p", weights * err, F.one_hot(step_phase, N_PHASES).to(err))
        logged = {
            "l1_loss": (valid * err).sum() / norm,
            "probe_loss": (weights * err_probe).sum() / norm,
            "needle_loss": (weights * err_needle).sum() / norm,
            **{f"loss_{Phase(i).name.lower()}": by_phase[i] / norm for i in range(N_PHASES)},
        }
        per_sample = (weights * err).sum(1) / (valid.sum(1).clamp_min(1) * n_dims)
        loss = logged["probe_loss"] + logged["needle_loss"]
        if out["mu"] is not None:
            kld = (
                -0.5 * (1 + out["log_sigma_x2"] - out["mu"] ** 2 - out["log_sigma_x2"].exp())
            ).sum(-1)
            logged["kld_loss"] = kld.mean()
            loss = loss + self.config.kl_weight * logged["kld_loss"]
            per_sample = per_sample + self.config.kl_weight * kld
        if out["phase_logits"] is not None:
            ce = F.cross_entropy(out["phase_logits"], phase, reduction="none")
            logged["phase_head_loss"] = ce.mean()
            logged["phase_head_acc"] = (out["phase_logits"].argmax(-1) == phase).to(ce).mean()
            loss = loss + self.config.phase_head_loss_weight * logged["phase_head_loss"]
            per_sample = per_sample + self.config.phase_head_loss_weight * ce
        values = torch.stack([v.detach() for v in logged.values()]).tolist()
        loss_dict = dict(zip(logged, values, strict=True))
        if reduction == "none":
            return per_sample, loss_dict
        return loss, loss_dict
