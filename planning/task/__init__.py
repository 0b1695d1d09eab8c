"""The planned task as plain values for control: surfaces, contacts and their force profiles, and the cell task."""
