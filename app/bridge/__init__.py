"""The device bridge: assistlab talking UDP to a haptic device that runs its own 1 kHz loop.

- :mod:`~assistlab.app.bridge.protocol`: the packets (documented as C structs);
- :mod:`~assistlab.app.bridge.safety`: the device side's reference behaviour (table, watchdog, limits, e-stop);
- :mod:`~assistlab.app.bridge.emulator`: a reference device, the pymunk world at 1 kHz on the wall clock;
- :mod:`~assistlab.app.bridge.client`: assistlab's side (handshake, table and direct modes).
"""
