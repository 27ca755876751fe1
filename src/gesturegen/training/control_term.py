"""The generator's control term (``loss.control``): does the motion read back as requested?

Reconstruction teaches the generator what the data does under its own label tables; it does
not teach it to obey a table that the data never shows (docs/decisions.md, "A control term:
the guide recogniser"). This term runs the frozen guide recogniser (a second recogniser,
:class:`~gesturegen.training.embedder_stage.GuideStage`; evaluation scores with the other) on
generated motion and takes its cross-entropy against the requested hand groups, on a second
forward pass of a ``train.control_edit_prob`` share of the batch's annotated samples under
edited tables (:class:`~gesturegen.training.label_edits.LabelEditor`). No target motion exists
for those, so nothing else judges them; the samples under their own tables are left to the
reconstruction terms (scoring them as well, measured on one training seed, left counterfactual
control where it was, 0.756 against 0.758, and the level of motion on a real voice at 0.14 of
real mocap against 0.23; docs/decisions.md).

Frames are scored from the first generated frame on (the seed frames are given); ``-1``
(not requested, or dropped by the training-time label drop) is ignored. With
``train.control_scope: changed`` only the groups whose row the edit changed are scored in each
sample: a table with one group edited then asks for that group alone, as a one-group request
does, and the groups left as they were may give way to it (with ``all``, the default, every
hand group is held to the edited table, so an edit that contradicts its other groups pulls
the motion two ways). Gradients reach the generator through the guide, whose weights stay
fixed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch
from torch import Tensor

from gesturegen.config import ExperimentConfig
from gesturegen.data.batch import GestureBatch
from gesturegen.labels import LabelSchema
from gesturegen.losses.recognizer import recognizer_loss
from gesturegen.models.conditioning import GeneratorInputs
from gesturegen.models.generator import GeneratorOutput
from gesturegen.models.label_recognizer import LabelRecognizer
from gesturegen.training.form_term import FormTargets
from gesturegen.training.label_edits import LabelEditor


def control_on(cfg: ExperimentConfig) -> bool:
    """Whether ``cfg`` trains with the control term, and so needs the guide: ``loss.control >
    0`` and a generator with label input (without it there is nothing to obey)."""
    return cfg.loss.control > 0 and cfg.generator.use_labels


class ControlTerm:
    """The guides' cross-entropy on generated motion against the requested hand groups.

    Args:
        guide: the frozen guide recogniser (eval mode, no trainable parameters), or several
            (``recognizer.guides``): the term is then the mean of their cross-entropies.
        schema: the label schema (which groups are hand groups, how the hands swap).
        seed_frames: M, the given frames at the start of every window (not scored).
        edit_prob: share of the annotated samples generated again under an edited table.
        scope: ``"all"`` hand groups judged, or only the ``"changed"`` ones.
        fps: frames per second, which sets how far an edit may retime a hand (0: never).
        noise: std of the Gaussian noise added to the generated motion before the guide
            reads it (``train.control_noise``; 0: clean).
        rotate: with several guides, each call of :meth:`terms` with a ``step`` reads only
            guide ``step mod n`` (``train.control_rotate_guides``) instead of all.
        forms: the form terms scored on the same edited generations, by their loss key
            (``"form"``: the arm's size and distance from the body, ``"form_velocity"``: how
            the wrist moves, ``"form_place"``: where it works;
            :data:`~gesturegen.training.form_term.FORM_TERMS`); None or empty: none.
    """

    def __init__(
        self,
        guide: LabelRecognizer | Sequence[LabelRecognizer],
        schema: LabelSchema,
        seed_frames: int,
        edit_prob: float,
        scope: str = "all",
        fps: float = 0.0,
        noise: float = 0.0,
        forms: Mapping[str, FormTargets] | None = None,
        rotate: bool = False,
    ) -> None:
        many = guide if isinstance(guide, Sequence) else [guide]
        self.guides = [g.eval().requires_grad_(False) for g in many]
        self.editor = LabelEditor.from_schema(schema, fps)
        categorical = [g.index for g in schema.categorical_groups]
        self.heads = [categorical.index(r) for r in self.editor.rows]  # guide head per row
        self.seed_frames = seed_frames
        self.edit_prob = edit_prob
        self.scope = scope
        self.noise = noise
        self.forms = dict(forms or {})
        self.rotate = rotate

    def score(self, motion: Tensor, labels: Tensor, step: int | None = None) -> Tensor:
        """Cross-entropy of the guides on ``motion (B, T, J, 3)`` against ``labels (B, G, T)``
        over the hand groups, frames ``M..T-1`` (the mean over the guides; with
        :attr:`rotate` and a ``step``, guide ``step mod n`` alone)."""
        m = self.seed_frames
        guides = self.guides
        if self.rotate and step is not None:
            guides = [guides[step % len(guides)]]
        losses = []
        for guide in guides:
            logits = guide(motion)
            hand = [logits[h][:, m:] for h in self.heads]
            losses.append(recognizer_loss(hand, labels[..., m:], self.editor.rows))
        return torch.stack(losses).mean()

    def __call__(
        self,
        generate: Callable[[GeneratorInputs], GeneratorOutput],
        batch: GestureBatch,
    ) -> Tensor:
        """The term for a training batch: a share of its annotated samples generated again
        under edited tables and scored against them.

        Args:
            generate: the (wrapped) generator's forward.
            batch: the training batch (after mirroring).

        Returns:
            Scalar; a constant 0 when no sample is edited.
        """
        return self.terms(generate, batch)["control"]

    def terms(
        self,
        generate: Callable[[GeneratorInputs], GeneratorOutput],
        batch: GestureBatch,
        step: int | None = None,
    ) -> dict[str, Tensor]:
        """``{"control": the guides' cross-entropy}``, and each of :attr:`forms` by its key
        (the form terms on the same edited generations); constant zeros when no sample is
        edited. ``step``: the training step (which guide reads, with :attr:`rotate`)."""
        annotated = batch.annotated.to(batch.motion.device)
        pick = annotated & (torch.rand(len(batch), device=batch.motion.device) < self.edit_prob)
        if not bool(pick.any()):
            zero = batch.motion.new_zeros(())
            return {"control": zero, **{k: zero for k in self.forms}}
        edited = batch.select(pick)
        before = edited.labels
        edited.labels = self.editor.edit(before)
        out = generate(GeneratorInputs.from_batch(edited, self.seed_frames))
        labels = edited.labels if out.labels is None else out.labels  # after the training drops
        if self.scope == "changed":
            changed = (edited.labels != before).any(dim=-1, keepdim=True)  # (B, G, 1)
            labels = torch.where(changed, labels, torch.full_like(labels, -1.0))
        motion = out.motion
        terms = {k: f.loss(motion, labels) for k, f in self.forms.items()}
        if self.noise > 0:
            motion = motion + self.noise * torch.randn_like(motion)
        return {"control": self.score(motion, labels, step), **terms}
