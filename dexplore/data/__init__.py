"""dexplore.data: human references (MoCap), their processing and quality checks, dataset
loaders, the synthetic corpus generator and the corpus API. Format: ``FORMAT.md``."""

from dexplore.data.corpus import Corpus, corpus_summary, default_corpus_path, load_corpus
from dexplore.data.object_meshes import reference_object_mesh, resolve_object_mesh
from dexplore.data.processing import CONTROL_FPS, mirror, resample, trim, trim_seconds
from dexplore.data.quality import QualityReport, QualityThresholds, quality_report
from dexplore.data.reference import FORMAT_VERSION, Reference, ReferenceError, load_reference, save_reference
from dexplore.data.velocities import angular_velocity, finite_difference, linear_velocity

__all__ = [
    "Corpus",
    "corpus_summary",
    "default_corpus_path",
    "load_corpus",
    "reference_object_mesh",
    "resolve_object_mesh",
    "CONTROL_FPS",
    "mirror",
    "resample",
    "trim",
    "trim_seconds",
    "QualityReport",
    "QualityThresholds",
    "quality_report",
    "FORMAT_VERSION",
    "Reference",
    "ReferenceError",
    "load_reference",
    "save_reference",
    "angular_velocity",
    "finite_difference",
    "linear_velocity",
]
