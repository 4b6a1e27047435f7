"""Tiny instruction sets shared by the lang tests."""

TINY = {
    "open_drawer": ["open the drawer", "pull the drawer open", "pull out the drawer", "slide the drawer out"],
    "turn_on_led": ["turn on the green led", "press the button to switch on the led", "make the led light up",
                    "switch the green light on"],
    "lift_red_block_table": ["pick up the red block", "lift the red block from the table",
                             "grab the red cube and lift it", "raise the red block off the desk"],
}
