"""dvao.ao"""
