"""Browser dashboard (viser); a pure subscriber of the onboard telemetry stream."""
