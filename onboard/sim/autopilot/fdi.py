"""The simulated autopilot's own FDI: the observer bank on the flight computer's samples, and its residuals.

The bank and the reconfiguration run as in the onboard runner (:func:`onboard.fdi.handling.fdi_update`)
while ``FDI_EN`` is 1, on each 250 Hz sample as the flight computer makes it; its events become STATUSTEXT (reconfiguration: WARNING, the others: CRITICAL),
and a detection not yet handled nor withdrawn makes the HEARTBEAT's system status CRITICAL.

FDI residuals: NAMED_VALUE_FLOAT ``FDI_R0`` (nominal hypothesis) .. ``FDI_R6`` ("rotor i
failed"), rad/s, and ``FDI_THR`` (the detection threshold now), all with the same
``time_boot_ms``: 50 Hz on the offboard link, the ``FDI_RES_RATE`` parameter (4 Hz) on ground-station links
(:mod:`~onboard.sim.autopilot.telemetry`; SET_MESSAGE_INTERVAL on id 251 per link). NAMED_VALUE_FLOAT is what MAVLink
plotters chart by name: QGroundControl's MAVLink Inspector, MAVProxy's ``graph
NAMED_VALUE_FLOAT[FDI_R0].value``, MAVExplorer/mavgraph on a tlog, PlotJuggler.
"""

from __future__ import annotations

from onboard.fdi.bank import FdiBank
from onboard.fdi.handling import fdi_update  # the FDI step of the flight core too
from onboard.sim.autopilot.common import mavlink


class AutopilotFdi:
    """Mixin of :class:`~onboard.sim.autopilot.sitl.MavlinkSitl`: the FDI bank (``bank``, None without FDI)."""

    def _init_fdi(self, airframe, fdi, fdi_enabled: bool) -> None:
        """The bank of the ``airframe`` and ``fdi`` parameter sets (``fdi_enabled`` False: none)."""
        self.bank = FdiBank(airframe, fdi) if fdi_enabled else None
        self._fdi_status = self.bank.status() if self.bank is not None else None

    def _event(self, kind: str, text: str) -> None:
        sev = mavlink.MAV_SEVERITY_WARNING if kind == "reconfigure" else mavlink.MAV_SEVERITY_CRITICAL
        self.statustext(sev, text)

    def _fdi_sample(self, s) -> None:
        """One FDI sample through the bank as the flight computer makes it (each FDI period, on the world's thread
        under its lock, :meth:`~onboard.sim.realtime.PacedWorld.on_sample`): a reconfiguration takes effect at
        the next FDI period, and its STATUSTEXT goes out now, not at the next 50 Hz loop tick."""
        if self.bank is not None and self.params["FDI_EN"]:
            fdi_update(self.bank, self.link, s, self._event, self.link.vehicle.reconfiguration)

    def _fdi_tick(self) -> None:
        """The loop's part: the newest bank status for the residual messages; the queued samples are dropped (the
        bank had each as it was made, :meth:`_fdi_sample`)."""
        self.link.fdi_samples()  # keep the queue short
        if self.bank is not None:
            self._fdi_status = self.bank.status()

    def _fdi_unhandled(self) -> bool:
        """A detection neither handled (reconfigured) nor withdrawn: the HEARTBEAT says CRITICAL."""
        return self.bank is not None and self.bank.decision.detected_t_s is not None \
            and self.bank.decision.handled_rotor is None and not self.bank.decision.withdrawn

    def _fdi_report(self, out: dict) -> None:
        """The bank's decision as ``out["fdi"]`` (none without a bank), for the report: its latencies from the first
        injected fault (on the samples' times) and, ``reported_*``, to when its STATUSTEXT went out (vehicle clock:
        one FDI period later, the sample's end, as the bank takes each sample as it is made)."""
        if self.bank is not None:
            d = self.bank.decision
            t_f = self.injected[0].t_s if self.injected else None

            def since_fault(t):
                return None if t is None or t_f is None else round(t - t_f, 6)
            # the bank runs on each sample as it is made: its times are when the flight computer knew
            told = {}  # when its STATUSTEXT went out (vehicle clock)
            for t, _sev, text in self.events:
                for key, pat in (("detection", "failure detected"), ("identification", "identified as failed")):
                    if pat in text and t_f is not None and t >= t_f and key not in told:
                        told[key] = t
            out["fdi"] = {"detected_t_s": d.detected_t_s, "identified_rotor": d.identified_rotor,
                          "handled_rotor": d.handled_rotor, "detection_latency_s": since_fault(d.detected_t_s),
                          "identification_latency_s": since_fault(d.identified_t_s),
                          "reported_detection_latency_s": since_fault(told.get("detection")),
                          "reported_identification_latency_s": since_fault(told.get("identification"))}

    def _fdi_residuals(self, t_ms: int) -> list:
        """The NAMED_VALUE_FLOAT residuals and threshold of the newest bank status (none without a bank)."""
        fs = self._fdi_status
        if fs is None:
            return []
        out = [mavlink.MAVLink_named_value_float_message(t_ms, f"FDI_R{i}".encode(), float(r))
               for i, r in enumerate(fs.residuals)]
        out.append(mavlink.MAVLink_named_value_float_message(t_ms, b"FDI_THR", float(fs.thresholds[0])))
        return out
