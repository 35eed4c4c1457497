"""The feedback modes of 6.5.2.7, as pure computation: requests and the tracked body in, `TactorCommand`s out.

- `haptics.modes.augmentation`: a contact between the body and a game object becomes a direction and an intensity
  on the tactors nearest the contact;
- `haptics.modes.guidance`: two tactors per degree of freedom pull a limb towards a target rotation or position;
- `haptics.modes.saltation`: tactors pulsed in sequence make a stroke of a given speed (equations 6.1 and 6.2).
"""
