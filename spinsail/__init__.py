"""spinsail: flight-data analysis and validation for spinning solar sails.
"""
