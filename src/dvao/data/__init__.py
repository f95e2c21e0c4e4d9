"""dvao.data"""
