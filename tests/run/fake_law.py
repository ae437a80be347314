"""Test support: a stand-in for the control law the runner (rdht.run.runner) steps."""


class FakeLaw:
    """What the runner reads of a law, at the values most tests want: closed loop at 1 kHz,
    limited to 2 Nm, safe output 0, never in fault. A test's law subclasses it, gives ``step``
    and overrides what differs."""

    closed_loop = True
    dt = 1e-3
    torque_limit = 2.0
    safe_output = 0.0

    def fault(self):
        """The law's fault flag: 0, none."""
        return 0
