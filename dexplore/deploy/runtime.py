"""Run an exported model file: onnxruntime (ONNX) or torch.jit (TorchScript), on the CPU or
(TorchScript) one GPU. Inputs and outputs are float32 numpy arrays, names as `graph`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import DeployError
from .graph import INPUTS

__all__ = ["load_runtime"]


class OnnxRuntime:
    def __init__(self, path: Path, threads: int = 0, inputs=INPUTS):
        self.inputs = tuple(inputs)
        try:
            import onnxruntime as ort
        except ImportError:
            raise DeployError(f"{path}: running an ONNX export needs onnxruntime (pip install 'dexplore[deploy]')") from None

        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own Fail / InvalidGraph / ...
            raise DeployError(f"{path}: onnxruntime cannot load it ({type(e).__name__}: {str(e).splitlines()[0]})") from None
        self.outputs = [o.name for o in self.session.get_outputs()]

    def run(self, *arrays) -> tuple[np.ndarray, ...]:
        """The outputs for the inputs in the manifest's order (float32 arrays)."""
        return tuple(self.session.run(self.outputs, dict(zip(self.inputs, arrays))))


class TorchScriptRuntime:
    def __init__(self, path: Path, device: str = "cpu"):
        import torch

        import warnings

        try:
            with warnings.catch_warnings():  # torch marks TorchScript deprecated; the file is one
                warnings.simplefilter("ignore", DeprecationWarning)
                self.module = torch.jit.load(str(path), map_location=device).eval()
        except Exception as e:
            raise DeployError(f"{path}: torch.jit cannot load it ({type(e).__name__}: {str(e).splitlines()[0]})") from None
        self.torch, self.device = torch, torch.device(device)

    def run(self, *arrays) -> tuple[np.ndarray, ...]:
        """The outputs for the inputs in the manifest's order (float32 arrays)."""
        t = self.torch
        with t.inference_mode():
            out = self.module(*(t.from_numpy(np.ascontiguousarray(x)).to(self.device) for x in arrays))
        return tuple(o.cpu().numpy() for o in out)


def load_runtime(export_dir: Path, manifest: dict, device: str = "cpu", threads: int = 0):
    """The runtime of the export's model file (``device`` other than "cpu": TorchScript only);
    its ``run`` takes the manifest's ``io.inputs`` in order."""
    path = Path(export_dir) / manifest["model_file"]
    if manifest["format"] == "onnx":
        if device != "cpu":
            raise DeployError(f"{path}: an ONNX export runs on the CPU here (onnxruntime's CPU provider); "
                              f"export --format torchscript for {device}")
        return OnnxRuntime(path, threads, manifest["io"]["inputs"])
    return TorchScriptRuntime(path, device)
