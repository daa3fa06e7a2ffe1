"""Source demonstrations: scripted experts (stand-ins for teleoperation) and their datasets."""
