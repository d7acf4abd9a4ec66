"""`formctl track`: the overhead camera tracker, its calibration and its printable markers.

    formctl track --scenario S --camera 0 --send udp://127.0.0.1:5005
    formctl track --scenario S --video arena.mp4 --send udp://127.0.0.1:5005
    formctl track --scenario S --images 'frames/frame%05d.png' --fps 30 --send …
    formctl track --scenario S --stream tcp://127.0.0.1:5600 --send …   (a synthetic camera)
    formctl track calibrate --camera 0 --out calibration.json
    formctl track check --scenario S --camera 0 --out check.png   (is the set-up ready?)
    formctl track markers --ids 0-5 --size 0.05 --out markers.pdf
    formctl track board --out board.pdf

OpenCV (the ``camera`` extra) is imported inside the commands only. Importing this package
registers ``track`` (`tracker`) and its subcommands ``markers`` and ``board`` (`markers`),
``calibrate`` and ``check`` (`rig`); `options` holds what they share.
"""

# The subcommands are listed in the order they are registered: markers, board, calibrate, check.
from formctl.cli.track import markers, rig, tracker

__all__ = ["markers", "rig", "tracker"]
