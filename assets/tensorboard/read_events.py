"""Reads event files with TensorBoard's own reader and prints what it finds, one JSON object per
line: {"run", "tag", "step", "value"} for scalars, {"run", "tag", "text"} for text entries.

Usage: read_events.py LOGDIR. `run` is the event file's directory relative to LOGDIR.
Used by crates/pbrl-results/tests/tensorboard.rs; the reader is
tensorboard.backend.event_processing.event_file_loader, the loader TensorBoard's server uses,
which stops at a torn last record.
"""

import json
import os
import sys

from tensorboard.backend.event_processing import event_file_loader


def main(logdir):
    for root, _dirs, files in sorted(os.walk(logdir)):
        for name in sorted(files):
            if "tfevents" not in name:
                continue
            run = os.path.relpath(root, logdir)
            loader = event_file_loader.LegacyEventFileLoader(os.path.join(root, name))
            for event in loader.Load():
                for value in event.summary.value:
                    if value.HasField("simple_value"):
                        print(json.dumps({"run": run, "tag": value.tag, "step": event.step,
                                          "value": value.simple_value}))
                    elif value.metadata.plugin_data.plugin_name == "text":
                        text = value.tensor.string_val[0].decode("utf-8")
                        print(json.dumps({"run": run, "tag": value.tag, "text": text}))


if __name__ == "__main__":
    main(sys.argv[1])
