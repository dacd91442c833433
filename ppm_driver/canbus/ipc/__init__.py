"""``ppm_ipc``: a python-can interface joining the processes of one machine (:mod:`.bus`)."""
