"""One generation of the studio: the project's audio, words, timeline and settings -> a saved
version, chunk by chunk with progress.

It is ``pipe.generate`` of the same request, split so that progress can be reported:
:meth:`~gesturegen.pipeline.GesturePipeline.prepare` computes every chunk's inputs, then
:meth:`~gesturegen.pipeline.GesturePipeline.stream_prepared` generates them (progress = chunks
done / chunks). The motion equals ``pipe.generate`` of the request (``tests/test_studio_api.py``).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from gesturegen.data.features.audio import load_audio
from gesturegen.pipeline import GenerationRequest, GesturePipeline
from gesturegen.studio.jobs import Report
from gesturegen.studio.project import GenerationInputs, StudioProject

log = logging.getLogger(__name__)


def generation_request(pipe: GesturePipeline, inputs: GenerationInputs) -> GenerationRequest:
    """The request of a snapshot: ``audio.wav`` at the model's rate, words, timeline, settings.

    Raises:
        UserError: unreadable audio.
    """
    audio = load_audio(inputs.audio_path, pipe.cfg.data)
    s = inputs.settings
    return GenerationRequest(
        audio,
        pipe.sample_rate,
        list(inputs.words),
        inputs.timeline,
        s.speaker,
        s.seed,
        s.temperature,
    )


def check_request(pipe: GesturePipeline, request: GenerationRequest) -> None:
    """The cheap checks before a job starts: the speaker and the label table (a word entry
    whose word is not in the transcript).

    Raises:
        UserError: one line.
    """
    pipe.speaker_id(request.speaker)
    n = pipe.frames_for_samples(len(request.audio), request.sample_rate)
    pipe.label_table(request, n)


def generate_version(
    pipe: GesturePipeline,
    project: StudioProject,
    inputs: GenerationInputs,
    request: GenerationRequest,
    report: Report,
) -> str:
    """Generate ``request`` and save it as a new version of ``project``.

    Args:
        pipe: the model.
        project: where the version is saved.
        inputs: the snapshot the request was built from.
        request: :func:`generation_request` of ``inputs``.
        report: progress callback.

    Returns:
        The version id.
    """
    t0 = time.perf_counter()
    report(0.0, "preparing the inputs")
    prepared = pipe.prepare(request)
    n_chunks = max(1, prepared.plan.n_chunks)
    positions = np.zeros((prepared.n_frames, pipe.motion_space.n_joints, 3), np.float32)
    for k, chunk in enumerate(pipe.stream_prepared(prepared), 1):
        positions[chunk.start : chunk.start + len(chunk.positions)] = chunk.positions
        report(0.05 + 0.9 * k / n_chunks, f"generated chunk {k} of {n_chunks}")
    report(0.97, "saving")
    info = project.add_version(inputs, positions, pipe.fps, prepared.labels, prepared.speaker)
    seconds = time.perf_counter() - t0
    report(1.0, f"{info.frames} frames in {seconds:.1f} s")
    log.info("studio: %s (%s): %d frames in %.2f s", info.id, info.name, info.frames, seconds)
    return info.id
