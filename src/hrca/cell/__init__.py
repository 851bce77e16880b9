"""A cell: the devices of a cell file (or of the twin) and the sessions that run on them —
teaching and assembly — publishing an event stream that the CLI, panels, recorders and viewers
subscribe to."""
