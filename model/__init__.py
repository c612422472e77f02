"""Physics and control laws of the ball-screw drive, plain Python (standard library only).

Nothing here imports numpy or FMI code: the same modules are bundled into the FMUs, which must run
with nothing but a Python interpreter.
"""
