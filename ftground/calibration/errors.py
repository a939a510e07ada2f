"""The one error of the calibration package: bad input, with the reason (the CLI prints it as one line)."""


class CalibrationError(ValueError):
    """Bad input to the calibration (board spec, files, too few views), with the reason."""
