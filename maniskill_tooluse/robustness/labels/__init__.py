"""Labels and their datasets: MEE/PCC labels, simulator escapes, settled starts, route libraries, the labelling job."""
