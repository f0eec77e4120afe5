"""The PICO localizer service (not implemented yet)."""
