"""The blocks a closed loop packed as one FMU is assembled from: the scenarios' signals of time
(``signals``) and the conversion of a value between two FMUs' units (``transformation``)."""
