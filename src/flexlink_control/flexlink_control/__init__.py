"""The tip feedback controller of thesis eq. 4.1 and the controller node."""
