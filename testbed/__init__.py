"""Hardware in the loop: the testbed's UDP protocol (``protocol``), and next to it the testbed
emulator and the bridge FMU that speak it (see docs/testbed-protocol.md)."""
