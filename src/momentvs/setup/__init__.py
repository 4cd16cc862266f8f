"""The lab as data: the thesis' set-up constants (:mod:`.lab`) and its reference tables
(:mod:`.reference`, shipped as package data)."""
