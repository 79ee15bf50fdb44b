"""Reads an MCAP file written by `gaitfind --mcap` with the independent Python `mcap` reader
and checks its contract; run by crates/cli/tests/mcap.rs when GAITFIND_PYTHON_MCAP=1 (which
makes the same checks with the Rust `mcap` crate in every run).

Usage: read_mcap.py FILE --energy E --energy-tol TOL --kind KIND --model-file PATH
                    [--frames N] [--search NAME] [--solution] [--trace]

--frames defaults to the count the metadata record states; --energy is the first frame's.

Exits 0 and prints one line `ok: …` when every check holds; exits 1 with the failed check on
stderr otherwise, and 3 when the `mcap` package is missing.
"""

import argparse
import json
import sys

try:
    from mcap.reader import make_reader
except ImportError:
    sys.stderr.write(
        "the Python package `mcap` is not installed (python3 -m pip install mcap; "
        ".ci/run installs it)\n"
    )
    sys.exit(3)


def check(cond, what):
    if not cond:
        sys.stderr.write(f"check failed: {what}\n")
        sys.exit(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--frames", type=int)
    ap.add_argument("--energy", type=float, required=True)
    ap.add_argument("--energy-tol", type=float, required=True)
    ap.add_argument("--kind", required=True)
    ap.add_argument("--model-file", required=True)
    ap.add_argument("--search")
    ap.add_argument("--solution", action="store_true")
    ap.add_argument("--trace", action="store_true")
    a = ap.parse_args()

    with open(a.file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        check(summary is not None, "the file has a summary section")
        check(len(summary.chunk_indexes) > 0, "chunk indexes (seekable)")

        metas = list(reader.iter_metadata())
        check([m.name for m in metas] == ["gaitfind"], "one metadata record `gaitfind`")
        meta = metas[0].metadata
        if a.frames is None:
            a.frames = int(meta["frames"])
        check(a.frames > 1, f"{a.frames} frames")

        expected = {
            "/scene": ("foxglove.SceneUpdate", "jsonschema", "json"),
            "/state": ("gaitfind.State", "jsonschema", "json"),
        }
        channels = {}
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            channels[ch.topic] = (schema.name, schema.encoding, ch.message_encoding)
            title = json.loads(schema.data).get("title")
            check(title == schema.name, f"{ch.topic}: schema title {title!r}")
        check(channels == expected, f"channels {channels}")
        counts = {
            summary.channels[i].topic: n
            for i, n in summary.statistics.channel_message_counts.items()
        }
        check(
            counts == {"/scene": a.frames, "/state": a.frames},
            f"statistics: {counts}, expected {a.frames} per channel",
        )

        check(meta["kind"] == a.kind, f"metadata kind {meta['kind']}")
        check(meta["frames"] == str(a.frames), f"metadata frames {meta['frames']}")
        check(meta["search"] == (a.search or ""), f"metadata search {meta['search']}")
        check(meta.get("version"), "metadata version")
        json.loads(meta["solution"])
        json.loads(meta["parameters_set"])

        attachments = {x.name: x for x in reader.iter_attachments()}
        names = {"model.toml", "solution.json"} if a.solution else {"model.toml"}
        check(set(attachments) == names, f"attachments {sorted(attachments)}")
        model = attachments["model.toml"]
        check(model.media_type == "application/toml", "model.toml media type")
        with open(a.model_file, "rb") as m:
            check(model.data == m.read(), "model.toml is the model file's text")
        if a.solution:
            sol = json.loads(attachments["solution.json"].data)
            check(sol["x"] == json.loads(meta["solution"]), "solution.json x")

        # Read every message back in log-time order, not trusting the statistics.
        n = {"/scene": 0, "/state": 0}
        times = []
        first = {}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            n[channel.topic] += 1
            check(message.publish_time == message.log_time, "publish time = log time")
            if channel.topic == "/state":
                times.append(message.log_time)
            first.setdefault(channel.topic, message)
        check(n == {"/scene": a.frames, "/state": a.frames}, f"messages read {n}")
        check(times[0] == 0, f"time starts at 0, not {times[0]} ns")
        check(all(b > a for a, b in zip(times, times[1:])), "times increase")

        state = json.loads(first["/state"].data)
        rel = abs(state["energy"] - a.energy) / abs(a.energy)
        check(rel <= a.energy_tol, f"first energy {state['energy']} vs {a.energy}")
        check(state["t"] == float(meta["t_first"]), "first t is the metadata's t_first")
        check(state["time"] == 0.0, "first time is 0")
        check(set(state["q"]) == set(state["qd"]) and state["q"], "q and qd by name")

        scene = json.loads(first["/scene"].data)
        ents = {e["id"]: e for e in scene["entities"]}
        ids = {"bodies", "surface", "trace"} if a.trace else {"bodies", "surface"}
        check(set(ents) == ids, f"entities {sorted(ents)}")
        segments = sum(len(pts) - 1 for pts in state["points"].values())
        bodies = ents["bodies"]
        check(
            len(bodies["lines"]) == segments,
            f"{len(bodies['lines'])} line primitives for {segments} segments",
        )
        check(all(len(l["points"]) == 2 for l in bodies["lines"]), "segments have 2 points")
        stamp = bodies["timestamp"]
        check(stamp == {"sec": 0, "nsec": 0}, f"entity timestamp {stamp}")
        # The scene is the x-z plane: a com sphere is at (x, 0, y) of a body's /state com.
        pos = bodies["spheres"][1]["pose"]["position"]
        coms = [pts["com"] for pts in state["points"].values()]
        check(
            pos["y"] == 0
            and any(abs(pos["x"] - c["x"]) < 1e-6 and abs(pos["z"] - c["y"]) < 1e-6 for c in coms),
            f"com sphere {pos} is none of the state's {coms}",
        )
        check(len(ents["surface"]["lines"]) == 1, "one ceiling/ground line")

    print(f"ok: {a.frames} frames, {segments} segments, energy {state['energy']}")


main()
