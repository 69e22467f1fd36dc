"""dexplore.deploy: exported policies (ONNX / TorchScript model + JSON manifest), the real-time
control loop that runs them (`Controller`) and a simulated robot to test it on."""

from .controller import Controller, Targets, TeacherSensing
from .errors import DeployError

__all__ = ["Controller", "DeployError", "Targets", "TeacherSensing"]
