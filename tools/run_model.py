#!/usr/bin/env python3
"""Serves one ONNX model in one runtime (a tools/pixor_runtimes adapter) to another
process, over stdin and stdout, one JSON object per line: `pixor verify --reference`
runs the network in runtimes it does not link.

On start it prints {"inputs": [...], "outputs": [...], "float64": bool} (the graph's
names, after --expose, and whether the runtime computes float64 as such). Then for each request line {"inputs": {NAME: "in.npy", ...}, "out": "DIR"}
it runs the model, writes output i (in the order of "outputs") to DIR/i.npy and prints
{"ok": true}, or {"error": "one line"}; it exits at the end of stdin.
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pixor_runtimes  # noqa: E402


# Replies go to the original stdout; anything else that writes there (a runtime's own
# C++ logging, a library's print) goes to stderr instead, so no stray line ever reads
# as a reply.
REPLIES = os.fdopen(os.dup(1), "w")
os.dup2(2, 1)
sys.stdout = sys.stderr


def reply(value):
    REPLIES.write(json.dumps(value) + "\n")
    REPLIES.flush()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runtime", required=True, help=f"an adapter's name (bundled: {', '.join(pixor_runtimes.RUNTIMES)})")
    parser.add_argument("--adapters", type=Path, help="a folder of further adapters, <runtime>.py each")
    parser.add_argument("--model", required=True, type=Path)
    parser.add_argument("--expose", default="", help="comma-separated inner tensors to add to the outputs")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    if args.adapters is not None:
        pixor_runtimes.add_adapters(args.adapters)
    try:
        import onnx

        module = pixor_runtimes.adapter(args.runtime)
        model = args.model.read_bytes()
        names = [n for n in args.expose.split(",") if n]
        model = pixor_runtimes.expose(model, names)
        graph = onnx.load_from_string(model).graph
        initializers = {t.name for t in graph.initializer}
        inputs = [i.name for i in graph.input if i.name not in initializers]
        run = module.open_model(model, args.threads)
    except Exception as e:  # every runtime raises its own types
        reply({"error": f"{args.runtime} cannot load it: {' '.join(str(e).split())}"})
        return 1
    outputs = [o.name for o in graph.output]
    reply({"inputs": inputs, "outputs": outputs, "float64": pixor_runtimes.computes_float64(module)})
    for line in sys.stdin:
        try:
            request = json.loads(line)
            feeds = {name: np.load(path) for name, path in request["inputs"].items()}
            results = run(feeds)
            out = Path(request["out"])
            for i, name in enumerate(outputs):
                np.save(out / f"{i}.npy", np.ascontiguousarray(results[name]))
            reply({"ok": True})
        except Exception as e:
            reply({"error": f"{args.runtime}: {' '.join(str(e).split())}"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
