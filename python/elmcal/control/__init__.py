"""The robot side: the cell (frames, configuration, IK), compensation of targets, the poses to measure
(planning), and the programs a controller runs (PDL2, URScript; Comau's conventions in comau)."""
