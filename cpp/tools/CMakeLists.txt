# Command-line tools are added with the controller loop (elmcal-controller).
