"""Resumable training state (written atomically) and the loss curve picture."""

import csv
import os
from pathlib import Path

import torch


def save(path, **state):
    tmp = Path(f"{path}.tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load(path):
    return torch.load(path, map_location="cpu", weights_only=False)


class LossLog:
    """losses.csv in the run folder: one row per step, appended, trimmed on resume."""

    FIELDS = ["step", "loss", "score", "geometry", "lr"]

    def __init__(self, path, resume_step):
        self.path = Path(path)
        rows = []
        if self.path.exists():
            with self.path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) < resume_step]
        with self.path.open("w", newline="") as f:
            writer = csv.DictWriter(f, self.FIELDS)
            writer.writeheader()
            writer.writerows(rows)
        self.rows = [{k: float(v) for k, v in r.items()} for r in rows]

    def append(self, **row):
        self.rows.append(row)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.FIELDS).writerow(row)

    def plot(self, png):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if not self.rows:
            return
        steps = [r["step"] for r in self.rows]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for key, colour in (("loss", "black"), ("score", "tab:red"), ("geometry", "tab:blue")):
            values = [r[key] for r in self.rows]
            window = max(1, len(values) // 100)
            smooth = [sum(values[max(0, i - window + 1): i + 1]) / len(values[max(0, i - window + 1): i + 1]) for i in range(len(values))]
            ax.plot(steps, smooth, color=colour, label=f"{key} (mean of {window})")
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_ylabel("loss per positive cell")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        tmp = f"{png}.tmp.png"
        fig.savefig(tmp, dpi=100)
        plt.close(fig)
        os.replace(tmp, png)
