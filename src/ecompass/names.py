"""Names the command line offers as choices, in a module that imports nothing.

The library modules that use them (:mod:`ecompass.fit`, :mod:`ecompass.heading_run`,
:mod:`ecompass.export`) take them from here, so ``ecompass --help`` can build every
command's options without loading numpy.
"""

#: Calibration models (:mod:`ecompass.fit`).
MODELS = ("auto", "offset", "diagonal", "full", "2d", "note-2d")
#: Magnetometer-to-accelerometer alignment choices (:mod:`ecompass.fit`).
ALIGN = ("auto", "on", "off")
#: ``ecompass heading --fusion`` (:mod:`ecompass.heading_run`).
FUSION_CHOICES = ("auto", "vqf", "off")
#: Export target name -> module of :mod:`ecompass.export`.
EXPORT_TARGETS = {
    "json": "json_",
    "c-header": "c_header",
    "px4-params": "px4",
    "ardupilot-params": "ardupilot",
    "motioncal": "motioncal",
    "fusion": "fusion",
    "matlab": "matlab",
    "nxp": "nxp",
}
