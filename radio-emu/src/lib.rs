//! The radio emulator: the only path between the buoys' zenoh sessions (built with the emulated swarm).
