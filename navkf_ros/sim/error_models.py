"""
The simulated world's error model, as the benchmarks read it from a YAML file.

``params/error_model_default.yaml`` spells out the built-in defaults;
``params/error_model_harsh.yaml`` is a worse robot and gyro. A file has up to three
sections: ``odometry`` (the fields of :class:`OdometryErrorModel`), ``gyro`` (the fields of
:class:`GyroErrorModel`) and ``estimator`` (:class:`EstimatorConfig` overrides).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Tuple

from navkf_ros.core.estimators import EstimatorConfig
from navkf_ros.sim.gyro_model import GyroErrorModel
from navkf_ros.sim.simulator import OdometryErrorModel

__all__ = ['ErrorModel']


@dataclass(frozen=True)
class ErrorModel:
    """
    The world a benchmark simulates, and what the filters are told about the sensors.

    ``odometry`` and ``gyro`` are the simulated errors (the truth); ``estimator`` holds
    :class:`EstimatorConfig` overrides: the sensor figures a user would put in the
    node's parameters from the data sheets (noise densities, prior uncertainties), never
    the run's true errors. Geometry always comes from the simulated robot.
    """

    odometry: OdometryErrorModel = OdometryErrorModel()
    gyro: GyroErrorModel = GyroErrorModel()
    estimator: Tuple[Tuple[str, Any], ...] = ()

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any]) -> 'ErrorModel':
        """
        Build from ``{'odometry': {...}, 'gyro': {...}, 'estimator': {...}}``.

        Keys are the fields of the dataclasses; every section is optional.

        Raises
        ------
        ValueError
            On an unknown section or key, or a bad value.

        """
        if not isinstance(d, Mapping):
            raise ValueError(f'an error model must be a mapping, got {d!r}')
        unknown = sorted(set(d) - {'odometry', 'gyro', 'estimator'})
        if unknown:
            raise ValueError(
                f'unknown error model section(s) {unknown}; known: estimator, gyro, odometry')
        overrides = dict(d.get('estimator') or {})
        EstimatorConfig.from_mapping(overrides)   # validate now, with a clear message
        return cls(OdometryErrorModel.from_mapping(d.get('odometry') or {}),
                   GyroErrorModel.from_mapping(d.get('gyro') or {}),
                   tuple(sorted(overrides.items())))

    @classmethod
    def load(cls, path: str) -> 'ErrorModel':
        """Read a YAML file (see :meth:`from_mapping`)."""
        import yaml
        with open(path, 'r') as fh:
            return cls.from_mapping(yaml.safe_load(fh) or {})

    def estimator_config(self, **kwargs: Any) -> EstimatorConfig:
        """Return the estimator configuration: defaults, overrides, then ``kwargs``."""
        values = dict(self.estimator)
        values.update(kwargs)
        return EstimatorConfig.from_mapping(values)
