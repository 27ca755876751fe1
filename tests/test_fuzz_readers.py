"""Every reader, fed broken files (issue 12, deliverable 9).

Fuzz cases are built from the real fixtures in ``../shared/fixtures`` by seeded mutation:
truncation at random points, flipped and spliced bytes, random bytes, empty files, numbers
replaced by ``1e308`` / ``nan`` / ``inf`` / ``-5`` / ``1e400``, swapped (reversed) times, and
re-encoding (UTF-16 with and without BOM, Latin-1, UTF-8 with BOM). Binary formats (WAV,
``.npz``) also get well-formed files with bad content (NaN samples, a zero sample rate, NaN
poses, wrong shapes, pickled arrays).

A reader may accept a mutated file when the result is still sound (finite, non-negative,
ordered times; finite motion and audio); otherwise it must raise
:class:`~gesturegen.errors.UserError` with one line that names the file. Anything else
(``IndexError``, ``UnicodeDecodeError``, ``struct.error``, ``BadZipFile``, a hang, NaN
accepted silently) is a failure. Most cases call the reader functions directly; a subset runs
the command line in-process and checks exit code 2, one error line, no traceback, and no
output written.
"""

from __future__ import annotations

import io
import json
import math
import re
import shutil
import signal
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from conftest import FIXTURES
from gesturegen.errors import UserError

SEED = 12
MIN_CASES = 200
HANG_S = 20  # a reader still busy after this long on a small file counts as hanging

pytestmark = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason=f"real-data fixtures {FIXTURES} not available"
)


# ----------------------------------------------------------------------------- mutations


@dataclass(frozen=True)
class Case:
    """One fuzz input: the bytes of a file of one reader family."""

    family: str
    mutation: str
    data: bytes
    filename: str

    @property
    def id(self) -> str:
        return f"{self.family}:{self.mutation}"


_NUMBER = re.compile(rb"(?<![\w.])-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.])")
_REPLACEMENTS = (b"1e308", b"nan", b"inf", b"-5", b"1e400", b"-1e308", b"99999999999999999999")


def _truncations(data: bytes, rng: np.random.Generator, n: int) -> list[tuple[str, bytes]]:
    points = sorted({int(p) for p in rng.integers(1, max(len(data), 2), n)})
    return [(f"truncate@{p}", data[:p]) for p in points]


def _flips(data: bytes, rng: np.random.Generator, n: int) -> list[tuple[str, bytes]]:
    out = []
    for k in range(n):
        buf = bytearray(data)
        for pos in rng.integers(0, len(buf), 1 + k * 3):
            buf[pos] ^= int(rng.integers(1, 256))
        out.append((f"flip{1 + k * 3}#{k}", bytes(buf)))
    return out


def _splices(data: bytes, rng: np.random.Generator, n: int) -> list[tuple[str, bytes]]:
    out = []
    for _ in range(n):
        pos = int(rng.integers(0, len(data) + 1))
        junk = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
        out.append((f"splice@{pos}", data[:pos] + junk + data[pos:]))
    return out


def _numbers(data: bytes, rng: np.random.Generator, every: bool = False) -> list[tuple[str, bytes]]:
    """Numbers of a text file replaced: one random number per replacement, and all of them."""
    spans = [m.span() for m in _NUMBER.finditer(data)]
    if not spans:
        return []
    out = []
    for rep in _REPLACEMENTS:
        a, b = spans[int(rng.integers(0, len(spans)))]
        out.append((f"number={rep.decode()}", data[:a] + rep + data[b:]))
    if every:
        out.append(("all-numbers=nan", _NUMBER.sub(b"nan", data)))
        out.append(("all-numbers=-5", _NUMBER.sub(b"-5", data)))
    return out


def _swap_pairs(data: bytes) -> list[tuple[str, bytes]]:
    """The first two numbers of every line exchanged (times reversed)."""
    lines = []
    for line in data.split(b"\n"):
        nums = list(_NUMBER.finditer(line))
        if len(nums) >= 2:
            (a0, a1), (b0, b1) = nums[0].span(), nums[1].span()
            line = line[:a0] + line[b0:b1] + line[a1:b0] + line[a0:a1] + line[b1:]
        lines.append(line)
    return [("swap-times", b"\n".join(lines))]


def _encodings(text: str) -> list[tuple[str, bytes]]:
    accented = text.replace("e", "é", 3)  # a few non-ASCII letters, so Latin-1 differs from UTF-8
    return [
        ("utf-16", accented.encode("utf-16")),
        ("utf-16-le-no-bom", accented.encode("utf-16-le")),
        ("utf-16-be", b"\xfe\xff" + accented.encode("utf-16-be")),
        ("latin-1", accented.encode("latin-1", errors="replace")),
        ("utf-8-bom", accented.encode("utf-8-sig")),
        ("cp1252-quotes", accented.replace('"', "\u201c").encode("cp1252", errors="replace")),
    ]


def _garbage(rng: np.random.Generator) -> list[tuple[str, bytes]]:
    return [
        ("empty", b""),
        ("random-bytes", rng.integers(0, 256, 4000, dtype=np.uint8).tobytes()),
        ("random-ascii", rng.integers(32, 127, 2000, dtype=np.uint8).tobytes()),
        ("nul-bytes", b"\x00" * 512),
    ]


def text_cases(
    family: str, seed_data: bytes, filename: str, rng: np.random.Generator, swap: bool = True
) -> list[Case]:
    text = seed_data.decode("utf-8-sig")
    items = [("original", seed_data)]
    items += _truncations(seed_data, rng, 6) + _flips(seed_data, rng, 4)
    items += _splices(seed_data, rng, 3) + _numbers(seed_data, rng, every=True)
    items += _encodings(text) + _garbage(rng)
    if swap:
        items += _swap_pairs(seed_data)
    return [Case(family, m, d, filename) for m, d in items]


def binary_cases(
    family: str, seed_data: bytes, filename: str, rng: np.random.Generator
) -> list[Case]:
    items = [("original", seed_data)]
    items += _truncations(seed_data, rng, 6) + _flips(seed_data, rng, 4)
    items += _splices(seed_data, rng, 3) + _garbage(rng)
    return [Case(family, m, d, filename) for m, d in items]


# ----------------------------------------------------------------------------- seeds


def _fixture(*parts: str) -> Path:
    p = FIXTURES.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real-data fixture {p} not available")
    return p


def _wav_bytes(audio: np.ndarray, sr: int, subtype: str = "PCM_16") -> bytes:
    buf = io.BytesIO()
    sf.write(buf, audio, sr, format="WAV", subtype=subtype)
    return buf.getvalue()


def _npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _speech_audio(seconds: float = 1.0) -> tuple[np.ndarray, int]:
    audio, sr = sf.read(_fixture("speech", "2_scott_0_2_2.wav"), dtype="float32")
    return audio[int(1.4 * sr) : int((1.4 + seconds) * sr)], sr  # speech starts at 1.45 s


def _short_bvh(name: str = "bandai_bye_normal_001.bvh", frames: int = 40) -> bytes:
    """The fixture's hierarchy with its first ``frames`` motion lines (a real, small BVH)."""
    text = _fixture("bvh", name).read_text("utf-8")
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    frame_time = next(ln for ln in lines if ln.startswith("Frame Time"))
    body = [ln for ln in lines[2:] if ln.strip()][:frames]
    return (head + f"MOTION\nFrames: {len(body)}\n{frame_time}\n" + "\n".join(body) + "\n").encode()


def _vtt_from_tsv(tsv: str) -> bytes:
    """A WebVTT file with one cue per three words of the real alignment."""
    rows = [ln.split(None, 2) for ln in tsv.splitlines() if ln.strip()]

    def stamp(t: float) -> str:
        return f"00:{int(t // 60):02d}:{t % 60:06.3f}"

    cues = ["WEBVTT", ""]
    for k in range(0, len(rows), 3):
        group = rows[k : k + 3]
        cues += [
            str(k // 3 + 1),
            f"{stamp(float(group[0][0]))} --> {stamp(float(group[-1][1]))}",
            " ".join(r[2] for r in group),
            "",
        ]
    return "\n".join(cues).encode()


def _timeline_from_words(tsv: str) -> dict:
    rows = [ln.split(None, 2) for ln in tsv.splitlines() if ln.strip()]
    return {
        "defaults": {"phrase_right": "iconic"},
        "intervals": [
            {
                "start": float(rows[1][0]),
                "end": float(rows[3][1]),
                "labels": {"phase_right": "stroke"},
            },
            {
                "start": float(rows[4][0]),
                "end": float(rows[6][1]),
                "labels": {"extent_left": "LARGE"},
            },
        ],
        "words": [
            {
                "word": rows[2][2],
                "occurrence": 1,
                "pad_before": 0.2,
                "labels": {"hand_shape_right": "C"},
            }
        ],
    }


def _saga_eaf_from_fixture() -> bytes:
    """The ELAN fixture with its gesture tier renamed to a SaGA phase tier holding phases."""
    text = _fixture("elan", "test_male.mp4.eaf").read_text("utf-8")
    assert text.count("TIER_ID=") == 1
    text = re.sub(r'TIER_ID="[^"]+"', 'TIER_ID="R.G.Right.Phase"', text)
    text = re.sub(
        r"<ANNOTATION_VALUE>[^<]*</ANNOTATION_VALUE>",
        "<ANNOTATION_VALUE>stroke</ANNOTATION_VALUE>",
        text,
    )
    return text.encode()


# ----------------------------------------------------------------------------- checks


def _finite_times(items) -> bool:
    return all(
        math.isfinite(a) and math.isfinite(b) and 0 <= a <= b
        for a, b in ((i.start, i.end) for i in items)
    )


def _check_words(words) -> None:
    assert isinstance(words, list) and _finite_times(words), words[:5]


def _check_timeline(tl) -> None:
    assert all(
        0 <= s.start < s.end and math.isfinite(s.end) and math.isfinite(s.value)
        for s in tl.intervals
    )
    assert all(
        math.isfinite(e.pad_before)
        and math.isfinite(e.pad_after)
        and e.pad_before >= 0 <= e.pad_after
        for e in tl.words
    )
    assert all(math.isfinite(v) for _, v in tl.defaults)
    assert all(math.isfinite(v) for e in tl.words for _, v in e.labels)


def _check_positions(positions, fps) -> None:
    assert positions.ndim == 3 and len(positions) >= 1 and np.isfinite(positions).all()
    assert math.isfinite(float(fps)) and float(fps) > 0, fps


def _check_bvh(result) -> None:
    positions, fps, names, parents = result  # read_bvh
    _check_positions(positions, fps)


def _check_motion(result) -> None:
    positions, conf, fps = result[:3]  # load_bvh_motion, load_smplx_motion, folder motion
    _check_positions(positions, fps)
    assert conf is None or (np.isfinite(conf).all() and conf.shape == positions.shape[:2])


def _check_audio(audio) -> None:
    assert audio.ndim == 1 and audio.size > 0 and np.isfinite(audio).all()


def _check_clip(clip) -> None:
    assert np.isfinite(clip.positions).all() and np.isfinite(clip.audio).all()
    assert _finite_times(clip.words) and _finite_times(clip.labels or [])


# ----------------------------------------------------------------------------- families


@dataclass
class Family:
    """A reader under fuzz: how to call it on a file and how to check what it returns."""

    name: str
    read: Callable[[Path], object]
    check: Callable[[object], None]
    cases: Callable[[np.random.Generator], list[Case]]
    setup: Callable[[Path], None] | None = None  # writes side files the reader needs


def _word_family(name: str, reader: str, fixture: Callable[[], bytes], filename: str) -> Family:
    def read(path: Path):
        from gesturegen.io import word_timings

        return getattr(word_timings, reader)(path)

    return Family(name, read, _check_words, lambda rng: text_cases(name, fixture(), filename, rng))


def _read_timeline(path: Path):
    from gesturegen.io.timeline import load_timeline

    return load_timeline(path)


def _timeline_yaml() -> bytes:
    import yaml

    tsv = _fixture("alignment", "tts_align_process.tsv").read_text("utf-8")
    return yaml.safe_dump(_timeline_from_words(tsv), sort_keys=False).encode()


def _timeline_json() -> bytes:
    tsv = _fixture("alignment", "tts_align_process.tsv").read_text("utf-8")
    return json.dumps(_timeline_from_words(tsv), indent=1).encode()


def _json_number_cases(rng: np.random.Generator) -> list[Case]:
    """JSON that Python's parser accepts although it is not JSON: NaN, Infinity, 1e400."""
    base = _timeline_json().decode()
    out = []
    for token in ("NaN", "Infinity", "-Infinity", "1e400", "-0.5", "true", "null", '"1.0"'):
        out.append(
            Case(
                "timeline-json",
                f"start={token}",
                base.replace("0.54", token, 1).encode(),
                "timeline.json",
            )
        )
        out.append(
            Case(
                "timeline-json",
                f"pad={token}",
                base.replace('"pad_before": 0.2', f'"pad_before": {token}').encode(),
                "timeline.json",
            )
        )
    return out


def _yaml_number_cases(rng: np.random.Generator) -> list[Case]:
    base = _timeline_yaml().decode()
    out = []
    for token in (
        ".nan",
        ".inf",
        "-.inf",
        "1e400",
        "1" + "0" * 400,
        "2001-01-01",
        "[1, 2]",
        "{a: 1}",
    ):
        out.append(
            Case(
                "timeline-yaml",
                f"start={token}",
                base.replace("0.54", token, 1).encode(),
                "timeline.yaml",
            )
        )
    out.append(
        Case(
            "timeline-yaml",
            "alias-bomb",
            b"a: &a [x, x]\nb: &b [*a, *a]\nintervals: *b\n",
            "timeline.yaml",
        )
    )
    return out


def _read_bvh(path: Path):
    from gesturegen.io.bvh import read_bvh

    return read_bvh(path)


def _load_bvh_motion(path: Path):
    from gesturegen.corpora.readers.bvh_mocap import load_bvh_motion

    return load_bvh_motion(path)


def _bvh_semantic_cases(rng: np.random.Generator) -> list[Case]:
    text = _short_bvh().decode()
    out = []
    for field, values in (
        ("Frames:", ("nan", "inf", "-3", "1e308", "0")),
        ("Frame Time:", ("nan", "inf", "0", "-0.1", "1e-320")),
    ):
        for v in values:
            mutated = re.sub(rf"{field}\s*\S+", f"{field} {v}", text, count=1)
            out.append(
                Case(
                    "bvh", f"{field.strip(':').replace(' ', '')}={v}", mutated.encode(), "take.bvh"
                )
            )
    out.append(
        Case(
            "bvh",
            "channels=1e9",
            re.sub(r"CHANNELS \d", "CHANNELS 1000000000", text, count=1).encode(),
            "take.bvh",
        )
    )
    out.append(
        Case(
            "bvh",
            "offset=1e308",
            re.sub(r"OFFSET \S+", "OFFSET 1e308", text, count=2).encode(),
            "take.bvh",
        )
    )
    deep = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n"
    deep += "JOINT j\n{\nOFFSET 0 1 0\n" * 5000 + "MOTION\n"
    out.append(Case("bvh", "deep-nesting", deep.encode(), "take.bvh"))
    return out


def _smplx_seed() -> dict[str, np.ndarray]:
    """A BEAT2-style SMPL-X take whose arms follow the real Bandai motion fixture."""
    from gesturegen.corpora.readers.bvh_mocap import load_bvh_motion

    rng = np.random.default_rng(SEED)
    n = 30
    poses = 0.05 * rng.standard_normal((n, 165))
    positions = load_bvh_motion(_fixture("bvh", "bandai_bye_normal_001.bvh"), fps_out=30.0)[0][:n]
    wave = positions[:, 7, 1] - positions[:, 7, 1].mean()  # the real right-wrist height curve
    poses[:, 17 * 3 + 2] += 2.0 * wave[:n] / max(np.abs(wave).max(), 1e-6)
    return {
        "poses": poses,
        "trans": np.zeros((n, 3)),
        "mocap_frame_rate": np.float64(30.0),
        "betas": np.zeros(300),
    }


def _smplx_cases(rng: np.random.Generator) -> list[Case]:
    seed = _smplx_seed()
    out = binary_cases("beat2", _npz_bytes(**seed), "2_scott_0_2_2.npz", rng)
    bad = {
        "poses=nan": {**seed, "poses": np.where(np.arange(165) == 9, np.nan, seed["poses"])},
        "poses=1e308": {**seed, "poses": np.full_like(seed["poses"], 1e308)},
        "poses=inf": {**seed, "poses": np.full_like(seed["poses"], np.inf)},
        "trans=nan": {**seed, "trans": np.full((30, 3), np.nan)},
        "trans=1e308": {**seed, "trans": np.full((30, 3), 1e308)},
        "fps=nan": {**seed, "mocap_frame_rate": np.float64(np.nan)},
        "fps=-5": {**seed, "mocap_frame_rate": np.float64(-5)},
        "fps=0": {**seed, "mocap_frame_rate": np.float64(0)},
        "fps=1e308": {**seed, "mocap_frame_rate": np.float64(1e308)},
        "fps=array": {**seed, "mocap_frame_rate": np.arange(3.0)},
        "fps=text": {**seed, "mocap_frame_rate": np.array("thirty")},
        "poses=1d": {**seed, "poses": seed["poses"][0]},
        "poses=text": {**seed, "poses": np.array(["a", "b"])},
        "poses=empty": {**seed, "poses": np.zeros((0, 165))},
        "no-poses": {k: v for k, v in seed.items() if k != "poses"},
        "poses=object": {**seed, "poses": np.array([{"x": 1}], dtype=object)},
    }
    for name, arrays in bad.items():
        out.append(Case("beat2", name, _npz_bytes(**arrays), "2_scott_0_2_2.npz"))
    return out


def _load_smplx(path: Path):
    from gesturegen.corpora.readers.beat2 import load_smplx_motion

    return load_smplx_motion(path)


def _audio_cases(rng: np.random.Generator) -> list[Case]:
    audio, sr = _speech_audio(0.5)
    pcm = _wav_bytes(audio, sr)
    out = binary_cases("audio", pcm, "talk.wav", rng)
    # header fields: sample rate (bytes 24-27), channels (22-23), bits (34-35), data size (40-43)
    for name, pos, value in (
        ("rate=0", 24, b"\x00\x00\x00\x00"),
        ("rate=huge", 24, b"\xff\xff\xff\x7f"),
        ("channels=0", 22, b"\x00\x00"),
        ("bits=3", 34, b"\x03\x00"),
        ("datasize=huge", 40, b"\xff\xff\xff\xff"),
        ("riff=broken", 0, b"RIFX"),
    ):
        buf = bytearray(pcm)
        buf[pos : pos + len(value)] = value
        out.append(Case("audio", name, bytes(buf), "talk.wav"))
    floats = audio.astype(np.float32).copy()
    floats[100] = np.nan
    out.append(Case("audio", "float-nan", _wav_bytes(floats, sr, "FLOAT"), "talk.wav"))
    floats[100] = np.inf
    out.append(Case("audio", "float-inf", _wav_bytes(floats, sr, "FLOAT"), "talk.wav"))
    out.append(
        Case(
            "audio",
            "float-1e38",
            _wav_bytes(np.full(800, 3e38, np.float32), sr, "FLOAT"),
            "talk.wav",
        )
    )
    out.append(Case("audio", "zero-samples", _wav_bytes(np.zeros(0, np.float32), sr), "talk.wav"))
    out.append(Case("audio", "rate=1", _wav_bytes(audio[:50], 1), "talk.wav"))
    out.append(Case("audio", "wrong-suffix-text", b"start end word\n0 1 hello\n", "talk.wav"))
    return out


def _load_audio(path: Path):
    from gesturegen.config import DataConfig
    from gesturegen.data.features.audio import load_audio

    return load_audio(path, DataConfig())


def _load_audio_file(path: Path):
    from gesturegen.corpora.readers.common import load_audio_file

    return load_audio_file(path)


# -- corpus folder: one real clip (Bandai motion, BEAT2 speech, real word timings), one file mutated


def _clip_files() -> dict[str, bytes]:
    from gesturegen.corpora.readers.bvh_mocap import load_bvh_motion
    from gesturegen.io.corpus_folder import write_clip
    from gesturegen.records import Clip, LabelInterval, WordTiming

    positions, conf, fps, _ = load_bvh_motion(_fixture("bvh", "bandai_bye_normal_001.bvh"))
    audio, sr = _speech_audio(1.0)
    n = int(round(1.0 * fps)) + 1
    rows = [
        ln.split(None, 2)
        for ln in _fixture("alignment", "tts_align_process.tsv").read_text().splitlines()
    ]
    words = [WordTiming(float(a), float(b), w) for a, b, w in rows if float(b) <= 1.0]
    clip = Clip(
        clip_id="clip",
        positions=positions[:n],
        fps=fps,
        audio=audio,
        sample_rate=sr,
        words=words,
        labels=[
            LabelInterval("phase_right", 0.2, 0.6, "stroke"),
            LabelInterval("extent_left", 0.1, 0.9, "LARGE"),
        ],
        speaker="scott",
        confidence=conf[:n],
        annotated_groups=("phase_right", "extent_left"),
    )
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        folder = write_clip(tmp, clip)
        return {p.name: p.read_bytes() for p in folder.iterdir()}


_CLIP_TEXT = ("words.tsv", "labels.tsv", "meta.json")


def _clip_cases(rng: np.random.Generator) -> list[Case]:
    files = _clip_files_cached()
    out = []
    for name in _CLIP_TEXT:
        cases = text_cases("clip", files[name], name, rng)
        out += [Case("clip", f"{name}:{c.mutation}", c.data, name) for c in cases[::2]]
    for name in ("motion.npz", "audio.wav"):
        cases = binary_cases("clip", files[name], name, rng)
        out += [Case("clip", f"{name}:{c.mutation}", c.data, name) for c in cases[::2]]
    positions = np.load(io.BytesIO(files["motion.npz"]))["positions"]
    for label, arrays in (
        ("positions=nan", {"positions": np.full_like(positions, np.nan), "fps": np.float32(15)}),
        ("fps=nan", {"positions": positions, "fps": np.float32(np.nan)}),
        ("fps=array", {"positions": positions, "fps": np.arange(3.0)}),
        ("positions=text", {"positions": np.array(["x"]), "fps": np.float32(15)}),
        ("positions=object", {"positions": np.array([None], dtype=object), "fps": np.float32(15)}),
    ):
        out.append(Case("clip", f"motion.npz:{label}", _npz_bytes(**arrays), "motion.npz"))
    meta = json.loads(files["meta.json"])
    for label, value in (
        ("groups=bogus", ["phase_rigth"]),
        ("groups=number", 5),
        ("annotated=str", None),
    ):
        m = dict(meta)
        if value is None:
            m["annotated"] = "yes"
        else:
            m["annotated_groups"] = value
        out.append(Case("clip", f"meta.json:{label}", json.dumps(m).encode(), "meta.json"))
    out.append(Case("clip", "meta.json:list", b"[1, 2]", "meta.json"))
    return out


def _setup_clip(folder: Path) -> None:
    for name, data in _clip_files_cached().items():
        if not (folder / name).exists():
            (folder / name).write_bytes(data)


_CACHE: dict[str, object] = {}


def _clip_files_cached() -> dict[str, bytes]:
    if "clip" not in _CACHE:
        _CACHE["clip"] = _clip_files()
    return _CACHE["clip"]  # type: ignore[return-value]


def _read_clip(path: Path):
    from gesturegen.io.corpus_folder import read_clip

    return read_clip(path.parent)


def _folder_motion(path: Path):
    from gesturegen.corpora.readers.folder import _load_motion

    return _load_motion(path, 15.0)


def _eaf_cases(rng: np.random.Generator) -> list[Case]:
    fixture = _fixture("elan", "test_male.mp4.eaf").read_bytes()
    out = text_cases("eaf", fixture, "labels.eaf", rng, swap=False)
    saga = _saga_eaf_from_fixture()
    out += [
        Case("eaf", f"saga:{c.mutation}", c.data, c.filename)
        for c in text_cases("eaf", saga, "labels.eaf", rng)[::2]
    ]
    return out


def _saga_side_files() -> dict[str, bytes]:
    """``rec.motion.npz`` (the Bandai fixture's motion) and ``rec.wav`` (BEAT2 speech)."""
    if "saga" not in _CACHE:
        files = _clip_files_cached()
        motion = np.load(io.BytesIO(files["motion.npz"]))
        _CACHE["saga"] = {
            "rec.motion.npz": _npz_bytes(positions=motion["positions"], fps=motion["fps"]),
            "rec.wav": files["audio.wav"],
        }
    return _CACHE["saga"]  # type: ignore[return-value]


def _setup_saga(folder: Path) -> None:
    for name, data in _saga_side_files().items():
        (folder / name).write_bytes(data)


def _read_saga(path: Path):
    from gesturegen.corpora.readers.saga import read_saga_recording

    clip, _, _ = read_saga_recording(path)
    return clip


def _check_saga_clip(clip) -> None:
    from gesturegen.io.corpus_folder import validate_clip

    validate_clip(clip)
    _check_clip(clip)


def _saga_cases(rng: np.random.Generator) -> list[Case]:
    cases = text_cases("saga", _saga_eaf_from_fixture(), "rec.eaf", rng)
    return [Case("saga", c.mutation, c.data, "rec.eaf") for c in cases[::2]]


def _sentence_cases(rng: np.random.Generator) -> list[Case]:
    tsv = _fixture("alignment", "tts_align_process.tsv").read_text().splitlines()
    words = [ln.split(None, 2) for ln in tsv if ln.strip()]
    lines = [
        f"RS;{int(float(g[0][0]) * 1000)};{int(float(g[-1][1]) * 1000)};{' '.join(w[2] for w in g)}"
        for g in (words[k : k + 5] for k in range(0, len(words), 5))
    ]
    cases = text_cases("sentences", "\n".join(lines).encode(), "rec.en.txt", rng)
    return [Case("sentences", c.mutation, c.data, c.filename) for c in cases]


def _read_sentences(path: Path):
    from gesturegen.corpora.readers.saga import read_sentence_file
    from gesturegen.records import WordTiming

    rows = read_sentence_file(path, duration=10.0)
    return [WordTiming(a, b, t) for a, b, t in rows]


# -- generic clip folders (import folder): take.npz, take.wav, take.tsv, labels.tsv, meta.json

_GENERIC = {  # file in SRC/take/ -> file of the real clip it is made from
    "take.npz": "motion.npz",
    "take.wav": "audio.wav",
    "take.tsv": "words.tsv",
    "labels.tsv": "labels.tsv",
    "meta.json": "meta.json",
}


def _setup_generic(folder: Path) -> None:
    files = _clip_files_cached()
    for name, source in _GENERIC.items():
        target = folder / "src" / "take" / name
        if not target.exists():
            target.write_bytes(files[source])


def _import_generic(path: Path):
    from gesturegen.corpora.readers.folder import import_folder
    from gesturegen.io.corpus_folder import read_clip

    src = path.parent.parent
    out = src.parent / "out"
    report = import_folder(src, out, progress=False)
    if not report.written:
        raise UserError(report.skipped[0][1] if report.skipped else f"{src}: nothing imported")
    return read_clip(out / "take")


def _generic_cases(rng: np.random.Generator) -> list[Case]:
    files = _clip_files_cached()
    out = []
    for name, source in _GENERIC.items():
        maker = binary_cases if name.endswith((".npz", ".wav")) else text_cases
        cases = maker("folder", files[source], name, rng)
        out += [
            Case("folder", f"{name}:{c.mutation}", c.data, f"src/take/{name}") for c in cases[::4]
        ]
    return out


def families() -> list[Family]:
    tsv = lambda: _fixture("alignment", "tts_align_process.tsv").read_bytes()  # noqa: E731
    return [
        _word_family(
            "textgrid",
            "read_textgrid",
            lambda: _fixture("speech", "2_scott_0_2_2.TextGrid").read_bytes(),
            "words.TextGrid",
        ),
        _word_family(
            "gentle",
            "read_gentle_json",
            lambda: _fixture("alignment", "tts_align.txt").read_bytes(),
            "words.json",
        ),
        _word_family("tsv", "read_tsv", tsv, "words.tsv"),
        _word_family("vtt", "read_webvtt", lambda: _vtt_from_tsv(tsv().decode()), "words.vtt"),
        _word_family("any-words", "read_word_timings", tsv, "words.txt"),
        Family(
            "timeline-json",
            _read_timeline,
            _check_timeline,
            lambda rng: (
                text_cases("timeline-json", _timeline_json(), "timeline.json", rng)
                + _json_number_cases(rng)
            ),
        ),
        Family(
            "timeline-yaml",
            _read_timeline,
            _check_timeline,
            lambda rng: (
                text_cases("timeline-yaml", _timeline_yaml(), "timeline.yaml", rng)
                + _yaml_number_cases(rng)
            ),
        ),
        Family("eaf", _read_timeline, _check_timeline, _eaf_cases),
        Family(
            "bvh",
            _read_bvh,
            _check_bvh,
            lambda rng: (
                text_cases("bvh", _short_bvh(), "take.bvh", rng, swap=False)
                + _bvh_semantic_cases(rng)
            ),
        ),
        Family(
            "bvh-mocap",
            _load_bvh_motion,
            _check_motion,
            lambda rng: [
                Case("bvh-mocap", c.mutation, c.data, c.filename)
                for c in text_cases(
                    "bvh", _short_bvh("bandai_guide_normal_001.bvh"), "take.bvh", rng, swap=False
                )[::3]
            ],
        ),
        Family("beat2", _load_smplx, _check_motion, _smplx_cases),
        Family(
            "folder-motion",
            _folder_motion,
            _check_motion,
            lambda rng: [
                Case("folder-motion", c.mutation, c.data, "clip.npz")
                for c in _smplx_cases(rng)[::3]
            ],
        ),
        Family("audio", _load_audio, _check_audio, _audio_cases),
        Family(
            "audio-import",
            _load_audio_file,
            _check_audio,
            lambda rng: [
                Case("audio-import", c.mutation, c.data, c.filename) for c in _audio_cases(rng)[::2]
            ],
        ),
        Family("clip", _read_clip, _check_clip, _clip_cases, setup=_setup_clip),
        Family("saga", _read_saga, _check_saga_clip, _saga_cases, setup=_setup_saga),
        Family("folder", _import_generic, _check_clip, _generic_cases, setup=_setup_generic),
        Family("sentences", _read_sentences, _check_words, _sentence_cases),
    ]


# ----------------------------------------------------------------------------- running


class _Hang(Exception):
    pass


def _alarm(signum, frame):  # pragma: no cover - only when a reader hangs
    raise _Hang()


def run_case(family: Family, case: Case, folder: Path) -> str | None:
    """Feed one case to its reader; ``None`` when it behaved, else what went wrong.

    The unmutated seed file (``original``) must be read without an error.
    """
    path = folder / case.filename
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(case.data)
    if family.setup is not None:
        family.setup(folder)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_S)
    try:
        result = family.read(path)
    except UserError as exc:
        msg = str(exc)
        if case.mutation.endswith("original"):
            return f"the real file itself fails: {msg!r}"
        if "\n" in msg or "\r" in msg:
            return f"UserError of several lines: {msg!r}"
        if case.filename not in msg:
            return f"UserError does not name {case.filename}: {msg!r}"
        return None
    except _Hang:
        return f"hangs (> {HANG_S} s)"
    except Exception as exc:  # noqa: BLE001 - the point of the test
        return f"{type(exc).__name__}: {str(exc)[:200]!r}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    try:
        family.check(result)
    except AssertionError as exc:
        return f"accepted unsound data: {str(exc)[:200]}"
    return None


def _all_cases() -> list[tuple[Family, Case]]:
    rng = np.random.default_rng(SEED)
    return [(fam, case) for fam in families() for case in fam.cases(rng)]


@pytest.fixture(scope="module")
def all_cases() -> list[tuple[Family, Case]]:
    return _all_cases()


def test_enough_cases(all_cases):
    assert len(all_cases) >= MIN_CASES
    per_family = {}
    for fam, _ in all_cases:
        per_family[fam.name] = per_family.get(fam.name, 0) + 1
    assert len(per_family) == len(families()) and min(per_family.values()) >= 8, per_family


FAMILIES = [
    "textgrid", "gentle", "tsv", "vtt", "any-words", "timeline-json", "timeline-yaml", "eaf",
    "bvh", "bvh-mocap", "beat2", "folder-motion", "audio", "audio-import", "clip", "saga",
    "sentences", "folder",
]  # fmt: skip


@pytest.mark.parametrize("family", FAMILIES)
def test_reader_gives_one_line_user_error_or_sound_data(family, all_cases, tmp_path):
    failures = []
    cases = [(f, c) for f, c in all_cases if f.name == family]
    assert cases
    for k, (fam, case) in enumerate(cases):
        problem = run_case(fam, case, tmp_path / f"case{k}")
        if problem:
            failures.append(f"{case.id}: {problem}")
        shutil.rmtree(tmp_path / f"case{k}", ignore_errors=True)
    assert not failures, "\n".join(failures)


# ----------------------------------------------------------------------------- command line


def _failing(all_cases, family: str, n: int, tmp: Path) -> list[Case]:
    """``n`` cases of ``family`` (spread over its mutations) that its reader rejects."""
    fam_cases = [(f, c) for f, c in all_cases if f.name == family]
    out = []
    for k, (fam, case) in enumerate(fam_cases):
        folder = tmp / f"probe-{family}-{k}"
        try:
            folder.mkdir(parents=True)
            (folder / case.filename).write_bytes(case.data)
            if fam.setup:
                fam.setup(folder)
            fam.read(folder / case.filename)
        except UserError:
            out.append(case)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    step = max(len(out) // n, 1)
    return out[::step][:n]


def _run_cli(capsys, argv: list[str]) -> tuple[int, str]:
    from gesturegen.cli import main

    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse and friends
        rc = exc.code
    return rc, capsys.readouterr().err


def _assert_one_line_exit_2(rc, err: str, command: str, named: str, *absent: Path) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith(f"gesturegen {command}: error: "), err
    assert named in lines[0], lines[0]
    for path in absent:
        assert not path.exists(), f"{path} was written"


class _StubPipeline:
    """Stands in for a trained run: ``generate`` must fail on its inputs before using it."""

    sample_rate = 16000
    fps = 15

    def __init__(self):
        from gesturegen.config import DataConfig
        from gesturegen.labels import load_schema

        class _Cfg:
            data = DataConfig()

        self.cfg = _Cfg()
        self.schema = load_schema()

    def generate(self, request):  # pragma: no cover - reaching it is the failure
        raise AssertionError("generate ran although an input file is broken")


@pytest.fixture
def stub_run(monkeypatch):
    from gesturegen import pipeline

    monkeypatch.setattr(
        pipeline.GesturePipeline,
        "from_checkpoint",
        classmethod(lambda cls, run_dir, device="cpu": _StubPipeline()),
    )


CLI_GENERATE = {  # family -> (option, count)
    "textgrid": ("--words", 3),
    "gentle": ("--words", 2),
    "tsv": ("--words", 3),
    "vtt": ("--words", 2),
    "timeline-json": ("--labels", 3),
    "timeline-yaml": ("--labels", 2),
    "eaf": ("--labels", 3),
    "audio": ("--audio", 4),
}


def test_generate_exits_2_on_broken_inputs(all_cases, stub_run, capsys, tmp_path):
    files = _clip_files_cached()
    good = {
        "--audio": ("talk.wav", files["audio.wav"]),
        "--words": ("words.tsv", files["words.tsv"]),
    }
    n = 0
    for family, (option, count) in CLI_GENERATE.items():
        for k, case in enumerate(_failing(all_cases, family, count, tmp_path)):
            folder = tmp_path / f"generate-{family}-{k}"
            folder.mkdir()
            paths = {}
            for opt, (name, data) in good.items():
                paths[opt] = folder / name
                paths[opt].write_bytes(data)
            paths[option] = folder / f"bad-{case.filename}"
            paths[option].write_bytes(case.data)
            out = folder / "out.npz"
            argv = ["generate", "--checkpoint", str(folder / "run"), "--out", str(out)]
            argv += [a for opt, path in paths.items() for a in (opt, str(path))]
            rc, err = _run_cli(capsys, argv)
            _assert_one_line_exit_2(rc, err, "generate", paths[option].name, out)
            n += 1
    assert n >= 20


def test_import_exits_2_and_writes_nothing_on_broken_sources(all_cases, capsys, tmp_path):
    n = 0
    for family, source, count in (("bvh", "bvh", 4), ("beat2", "beat", 4), ("saga", "saga", 3)):
        for k, case in enumerate(_failing(all_cases, family, count, tmp_path)):
            src = tmp_path / f"src-{family}-{k}"
            src.mkdir()
            (src / case.filename).write_bytes(case.data)
            if family == "saga":
                _setup_saga(src)
            out = tmp_path / f"out-{family}-{k}"
            rc, err = _run_cli(capsys, ["import", source, str(src), str(out), "--no-progress"])
            _assert_one_line_exit_2(rc, err, "import", case.filename, out)
            n += 1
    # a corpus folder whose only clip has one broken file
    for k, case in enumerate(_failing(all_cases, "clip", 6, tmp_path)):
        src = tmp_path / f"corpus-{k}"
        (src / "clip").mkdir(parents=True)
        (src / "splits.json").write_text('{"clip": "train"}')
        (src / "clip" / case.filename).write_bytes(case.data)
        _setup_clip(src / "clip")
        out = tmp_path / f"corpus-out-{k}"
        rc, err = _run_cli(capsys, ["import", "folder", str(src), str(out), "--no-progress"])
        _assert_one_line_exit_2(rc, err, "import", case.filename, out)
        n += 1
    assert n >= 15
