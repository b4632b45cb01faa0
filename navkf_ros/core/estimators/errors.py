"""The estimators' exceptions: one base class, input errors and out-of-order samples."""


class EstimatorError(Exception):
    """Base class of the estimators' errors."""


class EstimatorInputError(EstimatorError, ValueError):
    """An input the estimator cannot use: not finite, or missing."""


class OutOfOrderError(EstimatorError):
    """A sample is not newer than the previous one of the same stream."""
