"""Live calibration: stream samples from a device, refit as they arrive, send the result back.

One module per stage of the live flow:

``sources``     where the bytes or samples come from (serial, UDP, TCP, stdin, MAVLink, replay)
``lines``       splitting a byte stream into lines (CR, LF or CRLF)
``lineformat``  detecting and parsing the line format (MotionCal ``Raw:``/``Uni:``, number columns)
``recorder``    appending every valid sample to a file ``ecompass calibrate`` reads
``thinning``    the bounded, spatially thinned sample buffer
``motioncal``   MotionCal's four quality numbers (gaps, variance, wobble, fit error)
``guidance``    the motion still needed, from the empty regions of the sphere
``engine``      the incremental engine: background refits with the same fit and quality code as calibrate
``session``     the flow: source -> parser -> recorder -> engine -> views, stop rules, Ctrl-C
``terminal``    the rich terminal view
``web``         the browser view (http.server + server-sent events, assets shipped in the package)
``sendback``    sending the calibration to the device (MotionCal packet, MAVLink PARAM_SET)
"""
