"""Ground-station tools for the fault-tolerant hexarotor (the `ftground` CLI)."""
